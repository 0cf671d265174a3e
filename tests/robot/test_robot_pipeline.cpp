// grpo-robot end to end: typed turns and answers through every stage to the dry run with learning
// on; GRED commands through the strict parser; Retico ASR frames in and pycozmo commands out over
// loopback ZeroMQ, the frames written exactly as Retico's writer writes them.

#include "robot/robot_test_util.hpp"

#include <grpo/io/curve_certificate.hpp>
#include <grpo/robot/behavior.hpp>
#include <grpo/robot/cozmo_commands.hpp>
#include <grpo/robot/retico_wire.hpp>

#include <doctest/doctest.h>

#include <set>
#include <thread>

using namespace grpo;
using grpo::test::TempDir;
using nlohmann::json;

namespace {

std::vector<std::string> robot_args(const TempDir& tmp, const std::string& state) {
  const auto m = test::test_model_dir();
  return {test::robot_app(), "--policy", (m / "policy").string(), "--init-adapters", (m / "grpo").string(),
          "--state", (tmp / state).string(), "--batch", "2", "--sync-updates", "--threads", "1"};
}

std::string shell_join(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) s += "'" + a + "' ";
  return s;
}

const std::set<std::string> kLabels = {"Anger/Frustration", "Confusion/Sorrow/Boredom", "Disgust/Surprise/Fear",
                                       "Interest/Desire", "Joy/Hope", "Understanding/Gratitude"};

void check_turn_record(const json& r) {
  INFO(r.dump());
  CHECK(r["type"] == "robot_turn");
  CHECK(!r["id"].get<std::string>().empty());
  CHECK(!r["words"].empty());
  CHECK(!r["utterance"].get<std::string>().empty());
  const auto reply = r["reply"].get<std::string>();
  CHECK(!reply.empty());
  CHECK(std::count(reply.begin(), reply.end(), ' ') < 10);  // at most ten words
  REQUIRE(r["decision"].is_object());
  CHECK(kLabels.count(r["decision"]["emotion"].get<std::string>()) == 1);
  CHECK(r["decision"]["candidates"].size() == 4);
  const auto behavior = robot::parse_behavior(r["behavior"].get<std::string>());  // parses
  REQUIRE(r["executed"].size() == behavior.actions.size());
  double t = 0;
  for (std::size_t i = 0; i < behavior.actions.size(); ++i) {
    CHECK(r["executed"][i]["token"] == robot::to_string(behavior.actions[i]));
    CHECK(r["executed"][i]["start"].get<double>() == doctest::Approx(t));
    t += r["executed"][i]["duration"].get<double>();
  }
}

// The topics of the first `n` subscriptions that reach our stand-in for Retico's writer (an XPUB
// receives each as "\x01TOPIC"): grpo-robot has connected and subscribed once they are all here.
std::set<std::string> subscriptions(zmq::socket_t& xpub, std::size_t n, const std::filesystem::path& err) {
  std::set<std::string> subs;
  xpub.set(zmq::sockopt::rcvtimeo, 60000);
  while (subs.size() < n) {
    zmq::message_t m;
    REQUIRE_MESSAGE(xpub.recv(m), test::read_file(err));
    const auto s = m.to_string();
    if (!s.empty() && s[0] == '\x01') subs.insert(s.substr(1));
  }
  return subs;
}

}  // namespace

TEST_CASE("grpo-robot: typed turns and answers, stdin to the dry run, learning on") {
  TempDir tmp;
  test::write_file(tmp / "in.txt",
                   "Look, a rainbow!\n"
                   "y\n"
                   "My dog died yesterday.\n"
                   "that was wrong\n"
                   "\n"
                   "Can we play with the ball?\n"
                   "yes\n"
                   "I am so angry at you\n"
                   "oh no, that was wrong, robot\n"
                   "no I want the red one\n");  // a turn, not an answer; never answered
  const auto cmd = shell_join(robot_args(tmp, "state")) + "< " + test::quote(tmp / "in.txt") + " > " +
                   test::quote(tmp / "out.txt") + " 2> " + test::quote(tmp / "err.txt");
  REQUIRE_MESSAGE(test::run_shell(cmd).exit_code == 0, test::read_file(tmp / "err.txt"));
  const auto out = test::read_file(tmp / "out.txt");
  const auto err = test::read_file(tmp / "err.txt");
  CHECK(out.find("robot says: ") != std::string::npos);
  CHECK(out.find("  0.00 s  +") != std::string::npos);  // the dry-run timeline
  CHECK(out.find("[update 1 learned from 2 turns") != std::string::npos);
  CHECK(out.find("[update 2 learned from 2 turns") != std::string::npos);
  CHECK(err.find("5 turns, 4 answered, approval 50%, 2 updates") != std::string::npos);

  const auto records = test::read_jsonl(tmp / "state" / "robot.jsonl");
  REQUIRE(records.size() == 6);
  CHECK(records[0]["type"] == "robot_session");
  const std::vector<std::pair<std::string, std::string>> answers = {{"keyboard", "y"}, {"spoken", "that was wrong"},
                                                                     {"keyboard", "yes"}, {"spoken", "oh no, that was wrong, robot"}};
  const std::vector<bool> approved = {true, false, true, false};
  for (std::size_t i = 1; i < records.size(); ++i) {
    const auto& r = records[i];
    check_turn_record(r);
    CHECK(r["behavior_source"] == "synthesized");
    CHECK(r["input"] == "stdin");
    if (i <= 4) {
      REQUIRE(r["feedback"].is_object());
      CHECK(r["feedback"]["approved"] == approved[i - 1]);
      CHECK(r["feedback"]["via"] == answers[i - 1].first);
      CHECK(r["feedback"]["text"] == answers[i - 1].second);
      CHECK(r["feedback"]["rewards"].size() == 4);
    } else {
      CHECK(r["feedback"].is_null());
    }
  }
  CHECK(records[1]["utterance"] == "Look, a rainbow!");
  CHECK(records[1]["words"] == json({"Look,", "a", "rainbow!"}));
  CHECK(records[5]["utterance"] == "no I want the red one");
  // Learning happened between the turns: the last ones were decided by an updated policy.
  CHECK(records[1]["decision"]["policy_step"] == 0);
  CHECK(records[3]["decision"]["policy_step"] == 1);
  CHECK(records[5]["decision"]["policy_step"] == 2);
  // The emotion manager's own log and checkpoints are in the state, and the next run resumes it.
  CHECK(test::of_type(test::read_jsonl(tmp / "state" / "log.jsonl"), "update").size() == 2);
  test::write_file(tmp / "in2.txt", "Hello again!\n");
  const auto cmd2 = shell_join(robot_args(tmp, "state")) + "--quiet < " + test::quote(tmp / "in2.txt") + " > /dev/null 2> " +
                    test::quote(tmp / "err2.txt");
  REQUIRE(test::run_shell(cmd2).exit_code == 0);
  const auto again = test::read_jsonl(tmp / "state" / "robot.jsonl");
  REQUIRE(again.size() == 8);
  CHECK(again[6]["type"] == "robot_session");
  CHECK(again[6]["session"] == 2);
  CHECK(again[7]["decision"]["policy_step"] == 2);
  CHECK(again[7]["id"] == "s2-t1");
}

TEST_CASE("grpo-robot: a GRED model's text goes through the strict parser") {
  TempDir tmp;
  // A "GRED model" that answers every prompt with a behaviour whose head angle is out of range.
  test::write_file(tmp / "gred.sh",
                   "#!/bin/sh\nread prompt\ncase \"$prompt\" in *'Emotion: '*' <|endoftext|> Behaviors:') ;; *) exit 2;; esac\n"
                   "echo 'say_text_oh! oh!_1_1 display_oled_face_image_face17_0.2 set_head_angle_60_1 turn_in_place_90_200'\n");
  test::write_file(tmp / "broken.sh", "#!/bin/sh\necho 'say_text_woot!_1_1 turn_in_place_30'\n");  // incomplete, as GRED's can be
  test::write_file(tmp / "in.txt", "Look, a rainbow!\n");
  test::run_shell("chmod +x " + test::quote(tmp / "gred.sh") + " " + test::quote(tmp / "broken.sh"));

  struct Case {
    std::string command, source;
  };
  for (const auto& c : {Case{(tmp / "gred.sh").string(), "gred"}, Case{(tmp / "broken.sh").string(), "fallback"},
                        Case{(tmp / "missing.sh").string(), "synthesized"}}) {
    CAPTURE(c.command);
    auto args = robot_args(tmp, "state-" + c.source);
    args.insert(args.end(), {"--gred-command", c.command, "--quiet"});
    const auto cmd = shell_join(args) + "< " + test::quote(tmp / "in.txt") + " > /dev/null 2> " + test::quote(tmp / "err.txt");
    REQUIRE_MESSAGE(test::run_shell(cmd).exit_code == 0, test::read_file(tmp / "err.txt"));
    const auto records = test::read_jsonl(tmp / ("state-" + c.source) / "robot.jsonl");
    REQUIRE(records.size() == 2);
    const auto& r = records[1];
    check_turn_record(r);
    CHECK(r["behavior_source"] == c.source);
    const auto notes = r["behavior_notes"].dump();
    if (c.source == "gred") {
      // clamped (head 60 -> 44.5) and turned back to the person
      CHECK(r["behavior"] == "say_text_oh! oh!_1_1 display_oled_face_image_face17_0.2 set_head_angle_44.5_1 turn_in_place_90_200 turn_in_place_-90_200");
      CHECK(notes.find("60 degrees -> 44.5") != std::string::npos);
    } else if (c.source == "fallback") {
      CHECK(r["gred_text"] == "say_text_woot!_1_1 turn_in_place_30");
      CHECK(notes.find("behaviour token 2 'turn_in_place_30'") != std::string::npos);
      CHECK(notes.find("the fallback behaviour is used") != std::string::npos);
    } else {
      CHECK(notes.find("GRED command '" + c.command + "': cannot start: No such file or directory; a synthesized behaviour is used") != std::string::npos);
    }
  }
}

TEST_CASE("grpo-robot: Retico ASR frames in, feedback over ZeroMQ, pycozmo commands out (loopback)") {
  TempDir tmp;
  zmq::context_t ctx;
  // Our stand-in for Retico's ZeroMQ writer: it binds, and an XPUB tells us when the reader has subscribed.
  zmq::socket_t asr(ctx, zmq::socket_type::xpub);
  asr.bind("tcp://127.0.0.1:*");
  const auto asr_ep = asr.get(zmq::sockopt::last_endpoint);
  const auto robot_ep = test::free_endpoint();
  zmq::socket_t bridge(ctx, zmq::socket_type::sub);  // the pycozmo bridge
  bridge.set(zmq::sockopt::subscribe, "cozmo");
  bridge.connect(robot_ep);

  auto args = robot_args(tmp, "state");
  args.insert(args.end(), {"--input", "retico", "--retico-connect", asr_ep, "--executor", "zmq", "--robot-bind", robot_ep,
                           "--robot-wait-ms", "300", "--speech", "text"});
  test::Process robot(args, tmp / "err.txt");

  // Both subscriptions (asr, feedback) arrive as XPUB messages "\x01TOPIC".
  const auto subs = subscriptions(asr, 2, tmp / "err.txt");
  CHECK(subs == std::set<std::string>{"asr", "feedback"});  // bare topics: other frames get explained

  auto frame = [&](const std::string& text) { asr.send(zmq::buffer(text), zmq::send_flags::none); };
  // Exactly what Retico's writer sends: one frame per IU, keys in this order, Python's separators.
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.697636", "message": "look", "update_type": "UpdateType.ADD"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.797636", "message": "a", "update_type": "UpdateType.ADD"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.897636", "message": "rainbox", "update_type": "UpdateType.ADD"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.997636", "message": "rainbox", "update_type": "UpdateType.REVOKE"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:52.097636", "message": "rainbow", "update_type": "UpdateType.ADD"})");
  frame(R"(asrx_!_{"originatingTime": "2026-12-13T00:14:52.107636", "message": "other topic", "update_type": "UpdateType.ADD"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:52.197636", "message": "look", "update_type": "UpdateType.COMMIT"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:52.197636", "message": "a", "update_type": "UpdateType.COMMIT"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:52.197636", "message": "rainbow", "update_type": "UpdateType.COMMIT"})");

  // The bridge receives the behaviour, one command per action, in pycozmo's units.
  bridge.set(zmq::sockopt::rcvtimeo, 60000);
  std::vector<json> commands;
  do {
    zmq::message_t topic, body;
    REQUIRE_MESSAGE(bridge.recv(topic), test::read_file(tmp / "err.txt"));
    CHECK(topic.to_string() == "cozmo");
    REQUIRE(topic.more());
    REQUIRE(bridge.recv(body));
    commands.push_back(json::parse(body.to_string()));
  } while (commands.back()["seq"].get<std::size_t>() + 1 < commands.back()["count"].get<std::size_t>());
  const std::set<std::string> known = {"display_image", "say_text", "drive_wheels", "set_head_angle", "set_lift_height"};
  for (const auto& c : commands) {
    INFO(c.dump());
    CHECK(known.count(c["cmd"].get<std::string>()) == 1);
    if (c["cmd"] == "display_image") CHECK(robot::base64_decode(c["image"].get<std::string>()).size() == 512);
    if (c["cmd"] == "set_lift_height") CHECK((c["height"] >= 32.0 && c["height"] <= 92.0));
    if (c["cmd"] == "set_head_angle") CHECK((c["angle"] >= -0.44 && c["angle"] <= 0.78));
    if (c["cmd"] == "drive_wheels") CHECK(std::abs(c["lwheel_speed"].get<double>()) <= 200);
  }

  // A feedback message on its topic answers the turn.
  frame(R"(feedback_!_{"originatingTime": "2026-12-13T00:14:55.000000", "message": "that was right", "update_type": "UpdateType.ADD"})");
  const auto log = tmp / "state" / "robot.jsonl";
  auto turns = test::wait_for_records(log, "robot_turn", 1);
  robot.signal(SIGTERM);
  CHECK(robot.wait() == 0);
  turns = test::wait_for_records(log, "robot_turn", 1, 0);
  REQUIRE(turns.size() == 1);
  const auto& r = turns[0];
  check_turn_record(r);
  CHECK(r["input"] == "retico");
  CHECK(r["words"] == json({"look", "a", "rainbow"}));  // the revoked word is gone, the other topic ignored
  CHECK(r["utterance"] == "look a rainbow");
  REQUIRE(r["feedback"].is_object());
  CHECK(r["feedback"]["approved"] == true);
  CHECK(r["feedback"]["via"] == "zmq");
  CHECK(r["executed"].size() == commands.size());
  for (std::size_t i = 0; i < commands.size(); ++i)
    CHECK(r["executed"][i]["start"].get<double>() == doctest::Approx(commands[i]["start"].get<double>()));
}

TEST_CASE("grpo-robot: IncrementalizeASRModule's frames (ADDs, no COMMIT) end a turn after the silence; other frames explained once") {
  TempDir tmp;
  zmq::context_t ctx;
  zmq::socket_t asr(ctx, zmq::socket_type::xpub);
  asr.bind("tcp://127.0.0.1:*");
  auto args = robot_args(tmp, "state");
  args.insert(args.end(), {"--input", "retico", "--retico-connect", asr.get(zmq::sockopt::last_endpoint),
                           "--asr-silence-ms", "400", "--responder", "none"});
  test::Process robot(args, tmp / "err.txt");
  subscriptions(asr, 2, tmp / "err.txt");
  auto frame = [&](const std::string& text) { asr.send(zmq::buffer(text), zmq::send_flags::none); };
  // Sent at once, while the model may still be loading: subscribed first, nothing is lost.
  // What Retico's IncrementalizeASRModule gives its ZeroMQ writer: an ADD per increment of the
  // recognised text; the last is committed inside the IU, which the JSON frame does not carry.
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.697636", "message": "look a", "update_type": "UpdateType.ADD"})");
  frame(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.997636", "message": "rainbow", "update_type": "UpdateType.ADD"})");
  // Frames grpo-robot cannot read: a pickling writer's two-part message and a pickle in one frame,
  // feedback as COMMIT. Each kind is explained once on stderr.
  for (int i = 0; i < 2; ++i) {
    asr.send(zmq::buffer(std::string("asr")), zmq::send_flags::sndmore);
    asr.send(zmq::buffer(std::string("\x80\x04\x95\x10", 4)), zmq::send_flags::none);
    frame(std::string("asr_!_\x80\x04\x95\x10", 10));
    frame(R"(feedback_!_{"originatingTime": "2026-12-13T00:14:52.000000", "message": "yes", "update_type": "UpdateType.COMMIT"})");
  }
  std::string line;
  for (;;) {  // the decision's block on stdout
    line = robot.read_line();
    REQUIRE_MESSAGE(!line.empty(), test::read_file(tmp / "err.txt"));
    if (line.find("] emotion: ") != std::string::npos) break;
  }
  frame(R"(feedback_!_{"originatingTime": "2026-12-13T00:14:55.000000", "message": "yes", "update_type": "UpdateType.ADD"})");
  const auto log = tmp / "state" / "robot.jsonl";
  auto turns = test::wait_for_records(log, "robot_turn", 1);
  robot.signal(SIGTERM);
  CHECK(robot.wait() == 0);
  turns = test::wait_for_records(log, "robot_turn", 1, 0);
  REQUIRE(turns.size() == 1);
  CHECK(turns[0]["words"] == json({"look a", "rainbow"}));
  CHECK(turns[0]["utterance"] == "look a rainbow");
  REQUIRE(turns[0]["feedback"].is_object());
  CHECK(turns[0]["feedback"]["approved"] == true);
  const auto err = test::read_file(tmp / "err.txt");
  auto count = [&](const std::string& what) {
    std::size_t n = 0;
    for (auto at = err.find(what); at != std::string::npos; at = err.find(what, at + 1)) ++n;
    return n;
  };
  CHECK(count("ms without a word ended the utterance") == 1);
  CHECK(count("a message of several frames was dropped") == 1);
  CHECK(count("that are not JSON were dropped") == 1);
  CHECK(count("feedback sent as UpdateType.COMMIT is ignored") == 1);
  CHECK(err.find("subscribed to Retico words") < err.find("listening for Retico words"));
}

TEST_CASE("grpo-robot: replies from a ZeroMQ peer, behaviours from a Retico GRED peer (loopback)") {
  TempDir tmp;
  zmq::context_t ctx;
  // The reply peer (where ChildLM would run): a REP socket.
  zmq::socket_t childlm(ctx, zmq::socket_type::rep);
  childlm.bind("tcp://127.0.0.1:*");
  const auto reply_ep = childlm.get(zmq::sockopt::last_endpoint);
  // The GRED peer: it reads `emotion` frames from grpo-robot's PUB and answers with `gred` frames.
  const auto request_ep = test::free_endpoint();
  zmq::socket_t requests(ctx, zmq::socket_type::sub);
  requests.set(zmq::sockopt::subscribe, "emotion_!_");
  requests.connect(request_ep);
  zmq::socket_t answers(ctx, zmq::socket_type::xpub);
  answers.bind("tcp://127.0.0.1:*");
  const auto answer_ep = answers.get(zmq::sockopt::last_endpoint);

  std::string heard, request_frame, request_error;
  std::thread peers([&] {
    try {
      childlm.set(zmq::sockopt::rcvtimeo, 60000);
      requests.set(zmq::sockopt::rcvtimeo, 60000);
      answers.set(zmq::sockopt::rcvtimeo, 60000);
      zmq::message_t m;
      if (!answers.recv(m) || m.to_string() != std::string("\x01gred_!_", 8)) throw std::runtime_error("no subscription to gred");
      if (!childlm.recv(m)) throw std::runtime_error("no utterance for the reply peer");
      heard = m.to_string();
      childlm.send(zmq::buffer(std::string("Ooh! Rainbow! Pretty colors! So many colors, wow, yes, really big")),
                   zmq::send_flags::none);
      if (!requests.recv(m)) throw std::runtime_error("no emotion frame");
      request_frame = m.to_string();
      const auto req = robot::parse_retico_frame(request_frame);
      const auto inner = json::parse(req.message.get<std::string>());
      robot::ReticoMessage a;
      a.topic = "gred";
      a.originating_time = robot::retico_time_now();
      a.message = json{{"turn", inner["turn"]}, {"behavior", "display_oled_face_image_face3_1 say_text_yay!_1_1 set_lift_height_1.5_0.5"}}.dump();
      answers.send(zmq::buffer(robot::format_retico_frame(a)), zmq::send_flags::none);
    } catch (const std::exception& e) {
      request_error = e.what();
    }
  });
  test::write_file(tmp / "in.txt", "Look, a rainbow!\n");
  auto args = robot_args(tmp, "state");
  args.insert(args.end(), {"--responder", "zmq", "--reply-connect", reply_ep, "--gred-request-bind", request_ep, "--gred-connect",
                           answer_ep, "--gred-timeout-ms", "30000", "--quiet"});
  const auto cmd = shell_join(args) + "< " + test::quote(tmp / "in.txt") + " > /dev/null 2> " + test::quote(tmp / "err.txt");
  const int rc = test::run_shell(cmd).exit_code;
  peers.join();
  REQUIRE_MESSAGE(rc == 0, test::read_file(tmp / "err.txt"));
  REQUIRE_MESSAGE(request_error.empty(), request_error);
  CHECK(heard == "Look, a rainbow!");
  const auto req = robot::parse_retico_frame(request_frame);
  CHECK(req.topic == "emotion");
  CHECK(req.update_type == robot::UpdateType::kAdd);
  const auto inner = json::parse(req.message.get<std::string>());
  CHECK(inner["turn"] == "s1-t1");
  CHECK(inner["prompt"] == "<|startoftext|>Emotion: " + inner["emotion"].get<std::string>() + " <|endoftext|> Behaviors:");

  const auto records = test::read_jsonl(tmp / "state" / "robot.jsonl");
  REQUIRE(records.size() == 2);
  const auto& r = records[1];
  check_turn_record(r);
  CHECK(r["reply"] == "Ooh! Rainbow! Pretty colors! So many colors, wow, yes, really");  // cut to ten words
  CHECK(r["decision"]["emotion"] == inner["emotion"]);
  CHECK(r["behavior_source"] == "gred");
  CHECK(r["behavior"] == "display_oled_face_image_face3_1 say_text_yay!_1_1 set_lift_height_1_0.5");  // clamped
  CHECK(r["behavior_notes"].dump().find("set_lift_height") != std::string::npos);
}

// Key pairs as a user makes them (grpo keygen): Retico's, grpo-robot's, an allowed bridge's (its
// public certificate alone in bridges/, for --curve-clients) and one more, `other`.
namespace {
void curve_keys(const TempDir& tmp, const std::string& other) {
  for (const std::string who : {"retico", "robot", "bridges/bridge", other.c_str()})
    REQUIRE(test::run_shell(test::cli() + " keygen --out " + test::quote(tmp / who) + " > /dev/null").exit_code == 0);
  std::filesystem::rename(tmp / "bridges" / "bridge.key_secret", tmp / "bridge.key_secret");
}
}  // namespace

TEST_CASE("grpo-robot with CURVE: a peer without CURVE, a peer with another key and a bridge with a wrong server key are named on stderr") {
  TempDir tmp;
  zmq::context_t ctx;
  curve_keys(tmp, "other");
  auto cert = [&](const std::string& f) { return io::read_curve_certificate((tmp / f).string()); };
  zmq::socket_t asr(ctx, zmq::socket_type::xpub);  // Retico's writer, left without CURVE
  asr.bind("tcp://127.0.0.1:*");
  zmq::socket_t childlm(ctx, zmq::socket_type::rep);  // a reply peer with a key grpo-robot was not given
  childlm.set(zmq::sockopt::curve_server, 1);
  childlm.set(zmq::sockopt::curve_secretkey, cert("other.key_secret").secret_key);
  childlm.bind("tcp://127.0.0.1:*");
  const auto robot_ep = test::free_endpoint();
  zmq::socket_t bridge(ctx, zmq::socket_type::sub);  // the bridge's key is allowed, its server key is not grpo-robot's
  bridge.set(zmq::sockopt::curve_serverkey, cert("other.key").public_key);
  bridge.set(zmq::sockopt::curve_publickey, cert("bridge.key_secret").public_key);
  bridge.set(zmq::sockopt::curve_secretkey, cert("bridge.key_secret").secret_key);
  bridge.connect(robot_ep);
  auto args = robot_args(tmp, "state");
  args.insert(args.end(), {"--input", "retico", "--retico-connect", asr.get(zmq::sockopt::last_endpoint), "--executor", "zmq",
                           "--robot-bind", robot_ep, "--robot-wait-ms", "0", "--speech", "text", "--curve-key",
                           (tmp / "robot.key_secret").string(), "--curve-server-key", (tmp / "retico.key").string(),
                           "--curve-clients", (tmp / "bridges").string(), "--responder", "zmq", "--reply-connect",
                           childlm.get(zmq::sockopt::last_endpoint)});
  test::Process robot(args, tmp / "err.txt");
  const std::string reply_line = "grpo-robot: a CURVE handshake on --responder zmq (" + childlm.get(zmq::sockopt::last_endpoint) +
                                 ") failed: the peer closed the connection during the handshake";
  const std::string retico_line = "grpo-robot: a CURVE handshake on --input retico (" + asr.get(zmq::sockopt::last_endpoint) +
                                  ") failed: the peer does not use CURVE (mechanism mismatch); libzmq does not retry this link";
  const std::string bridge_line =
      "failed: a peer's hello does not decrypt: it holds another server key than this one's public key (further ones are not logged)";
  std::string err;
  for (int i = 0; i < 1200; ++i) {  // up to 2 minutes
    err = std::filesystem::exists(tmp / "err.txt") ? test::read_file(tmp / "err.txt") : "";
    if (err.find(retico_line) != std::string::npos && err.find(bridge_line) != std::string::npos &&
        err.find(reply_line) != std::string::npos)
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the bridge keeps retrying: still said once
  robot.signal(SIGTERM);
  CHECK(robot.wait() == 0);
  err = test::read_file(tmp / "err.txt");
  INFO(err);
  CHECK(err.find(retico_line) != std::string::npos);
  // The plain peer also closes the connection: that is not said as a second, wrong reason. A peer
  // that holds another key closes it on every attempt: said once, after a few seconds of it.
  const auto reply_at = err.find(reply_line);
  CHECK(reply_at != std::string::npos);
  const auto closed = err.find("the peer closed the connection");
  CHECK((closed > reply_at && closed < reply_at + reply_line.size()));
  CHECK(err.find("the peer closed the connection", closed + 1) == std::string::npos);
  CHECK(err.find("libzmq keeps retrying (said once)", reply_at) != std::string::npos);
  CHECK(err.find("grpo-robot: a CURVE handshake on --executor zmq (") != std::string::npos);
  const auto at = err.find(bridge_line);
  CHECK(at != std::string::npos);
  CHECK(err.find(bridge_line, at + 1) == std::string::npos);
}

TEST_CASE("grpo-robot with CURVE: encrypted Retico words and answer in, commands out only to an allowed bridge") {
  TempDir tmp;
  zmq::context_t ctx;
  curve_keys(tmp, "stranger");
  auto cert = [&](const std::string& f) { return io::read_curve_certificate((tmp / f).string()); };
  // Retico's writer as a CURVE server; grpo-robot must know its public key to connect.
  zmq::socket_t asr(ctx, zmq::socket_type::xpub);
  asr.set(zmq::sockopt::curve_server, 1);
  asr.set(zmq::sockopt::curve_secretkey, cert("retico.key_secret").secret_key);
  asr.bind("tcp://127.0.0.1:*");
  const auto asr_ep = asr.get(zmq::sockopt::last_endpoint);
  const auto robot_ep = test::free_endpoint();
  auto subscriber = [&](const std::string& key_secret) {
    zmq::socket_t s(ctx, zmq::socket_type::sub);
    const auto me = cert(key_secret);
    s.set(zmq::sockopt::curve_serverkey, cert("robot.key").public_key);
    s.set(zmq::sockopt::curve_publickey, me.public_key);
    s.set(zmq::sockopt::curve_secretkey, me.secret_key);
    s.set(zmq::sockopt::subscribe, "cozmo");
    s.connect(robot_ep);
    return s;
  };
  auto bridge = subscriber("bridge.key_secret");
  auto stranger = subscriber("stranger.key_secret");
  // The bridge's handshake, watched: the words go out only once it is through, so that the
  // behaviour is published to a bridge that is there (a PUB drops what nobody has subscribed to).
  REQUIRE(zmq_socket_monitor(bridge.handle(), "inproc://bridge-monitor", ZMQ_EVENT_HANDSHAKE_SUCCEEDED) == 0);
  zmq::socket_t monitor(ctx, zmq::socket_type::pair);
  monitor.connect("inproc://bridge-monitor");
  monitor.set(zmq::sockopt::rcvtimeo, 120000);

  auto args = robot_args(tmp, "state");
  args.insert(args.end(), {"--input", "retico", "--retico-connect", asr_ep, "--executor", "zmq", "--robot-bind", robot_ep,
                           "--robot-wait-ms", "0", "--speech", "text", "--curve-key", (tmp / "robot.key_secret").string(),
                           "--curve-server-key", (tmp / "retico.key").string(), "--curve-clients", (tmp / "bridges").string()});
  test::Process robot(args, tmp / "err.txt");
  subscriptions(asr, 2, tmp / "err.txt");  // grpo-robot connected over CURVE and subscribed
  zmq::message_t event, endpoint;
  REQUIRE_MESSAGE(monitor.recv(event), "the bridge's CURVE handshake did not succeed: " << test::read_file(tmp / "err.txt"));
  REQUIRE(monitor.recv(endpoint));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // its subscription follows the handshake
  for (const char* type : {"ADD", "COMMIT"})
    for (const char* word : {"look", "a", "rainbow"})
      asr.send(zmq::buffer(std::string(R"(asr_!_{"originatingTime": "2026-12-13T00:14:51.697636", "message": ")") + word +
                           R"(", "update_type": "UpdateType.)" + type + R"("})"),
               zmq::send_flags::none);
  // Generous: under a sanitizer beside other tests the model's load alone takes a while.
  bridge.set(zmq::sockopt::rcvtimeo, 120000);
  zmq::message_t topic, body;
  if (!bridge.recv(topic)) {
    robot.signal(SIGTERM);
    const auto out = robot.read_rest();
    robot.wait();
    FAIL_CHECK("the bridge got no command; stderr: " << test::read_file(tmp / "err.txt") << "\nstdout: " << out);
    return;
  }
  CHECK(topic.to_string() == "cozmo");
  REQUIRE(bridge.recv(body));
  CHECK(json::parse(body.to_string()).contains("cmd"));
  stranger.set(zmq::sockopt::rcvtimeo, 1000);
  zmq::message_t nothing;
  CHECK_FALSE(stranger.recv(nothing));  // its handshake was refused: not a single command
  // The turn is written when it is answered or at the end: answer it over the encrypted Retico link.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto out = robot.read_line(1000);
    if (out.find("did it fit?") != std::string::npos) break;
  }
  asr.send(zmq::buffer(std::string(R"(feedback_!_{"originatingTime": "2026-12-13T00:14:55.000000", "message": "yes", "update_type": "UpdateType.ADD"})")),
           zmq::send_flags::none);
  const auto turns = test::wait_for_records(tmp / "state" / "robot.jsonl", "robot_turn", 1, 120000);
  robot.signal(SIGTERM);
  CHECK(robot.wait() == 0);
  const auto err = test::read_file(tmp / "err.txt");
  REQUIRE_MESSAGE(turns.size() == 1, err);
  CHECK(turns[0]["words"] == json({"look", "a", "rainbow"}));
  CHECK(turns[0]["feedback"]["approved"] == true);
  CHECK(err.find("7 Retico frame(s) received") != std::string::npos);
  CHECK(err.find("grpo-robot: refused a connection from 127.0.0.1: unknown client key " + cert("stranger.key").public_key) !=
        std::string::npos);
  CHECK(err.find("CURVE handshake on") == std::string::npos);  // no link's handshake failed
  // A key without the peers' key is refused at start, naming the option.
  auto bad = robot_args(tmp, "state2");
  bad.insert(bad.end(), {"--input", "retico", "--retico-connect", asr_ep, "--curve-key", (tmp / "robot.key_secret").string()});
  const auto rc = test::run_shell(shell_join(bad) + " < /dev/null > /dev/null 2> " + test::quote(tmp / "err2.txt"));
  CHECK(rc.exit_code != 0);
  CHECK(test::read_file(tmp / "err2.txt").find("--input retico connects to a peer: --curve-key needs --curve-server-key") !=
        std::string::npos);
}

