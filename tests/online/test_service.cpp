// The multi-user service without its transport (grpo/online/service.hpp): users' own states on one
// shared base, turns of several users decided in one pass, saves on the saver thread, the LRU
// release at max_users, the admission wait, a state that cannot be opened, and the stop.

#include "online/online_test_util.hpp"

#include <grpo/online/service.hpp>

#include <doctest/doctest.h>

#include <chrono>
#include <map>
#include <stdexcept>

using grpo::online::parse_request;
using grpo::online::Service;
using grpo::online::ServiceOptions;
using grpo::test::TempDir;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

ServiceOptions service_options(const fs::path& root) {
  ServiceOptions so;
  so.online = grpo::test::model_options(root / "unused");  // state_dir: set per user by the service
  so.online.batch_turns = 100;                              // no update unless a case asks for one
  so.state_root = root.string();
  return so;
}

// Pumps (and waits for the background threads) until `count` replies came, or 120 s passed.
std::map<std::uint64_t, json> replies(Service& s, std::size_t count) {
  std::map<std::uint64_t, json> got;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (got.size() < count && std::chrono::steady_clock::now() < deadline) {
    for (auto& r : s.pump()) {
      CHECK_MESSAGE(got.count(r.ticket) == 0, "ticket " << r.ticket << " answered twice");
      got[r.ticket] = std::move(r.reply);
    }
    if (got.size() < count) s.wait(std::chrono::milliseconds(20));
  }
  REQUIRE_MESSAGE(got.size() == count, "got " << got.size() << " of " << count << " replies");
  return got;
}

json turn(const std::string& id, const std::string& human) {
  return json{{"type", "turn"}, {"id", id}, {"human", human}};
}

void submit(Service& s, std::uint64_t ticket, const std::string& user, const json& request) {
  s.submit(ticket, user, parse_request(request.dump()));
}

}  // namespace

TEST_CASE("service: two users, their own states, turns decided together, answers batched, saves, errors") {
  TempDir tmp;
  std::vector<std::string> notices;
  auto so = service_options(tmp.path());
  so.online.batch_turns = 2;
  so.on_notice = [&](const std::string& line) { notices.push_back(line); };
  Service service(so);

  // Both users loaded (on the loader thread, one after the other), then a turn of each pending
  // together: one pass through the shared frozen layers for both.
  submit(service, 100, "ann", {{"type", "stats"}});
  submit(service, 101, "ben", {{"type", "stats"}});
  auto r = replies(service, 2);
  CHECK(r[100].at("updates") == 0);
  CHECK(service.held_users() == 2);
  submit(service, 1, "ann", turn("a1", "Look, a rainbow!"));
  submit(service, 2, "ben", turn("b1", "I lost my kite."));
  r = replies(service, 2);
  for (const auto& [ticket, j] : r) {
    REQUIRE_MESSAGE(j.at("type") == "decision", j.dump());
    CHECK(j.at("batch") == 2);
  }
  CHECK(r[1].at("user") == "ann");
  CHECK(r[1].at("id") == "a1");
  CHECK(r[2].at("user") == "ben");
  CHECK(fs::is_directory(tmp / "users" / "ann"));
  CHECK(fs::is_directory(tmp / "users" / "ben"));
  CHECK(notices.size() == 2);
  CHECK(notices[0].find("user ann ready (session ") == 0);

  // ann's second turn, then her two answers, queued together: one batch of acks; the second
  // fills her update batch (batch_turns 2), whose event names her.
  submit(service, 3, "ann", turn("a2", "We won the cup!"));
  r = replies(service, 1);
  submit(service, 4, "ann", {{"type", "feedback"}, {"id", "a1"}, {"answer", "yes"}});
  submit(service, 5, "ann", {{"type", "feedback"}, {"id", "a2"}, {"approved", false}});
  submit(service, 6, "ann", {{"type", "feedback"}, {"id", "nope"}, {"approved", true}});
  submit(service, 7, "ben", {{"type", "stats"}, {"id", "q"}});
  submit(service, 8, "Not/A/User", turn("x", "hi"));
  r = replies(service, 5);
  CHECK(r[4].at("type") == "ack");
  CHECK(r[4].at("batch") == 3);
  CHECK(r[4].at("user") == "ann");
  CHECK(r[5].at("update_started") == true);
  CHECK(r[6] == json{{"type", "error"}, {"code", "unknown_turn"}, {"message", "no turn 'nope' in this session"},
                     {"id", "nope"}, {"user", "ann"}});
  CHECK(r[7].at("type") == "stats");
  CHECK(r[7].at("user") == "ben");
  CHECK(r[7].at("id") == "q");
  CHECK(r[8].at("code") == "bad_request");
  CHECK(r[8].at("user") == "Not/A/User");
  CHECK(fs::exists(tmp / "users" / "Not/A/User") == false);

  // A save is acknowledged after the checkpoint, which waits for ann's update; the update's event
  // names her.
  submit(service, 9, "ann", {{"type", "save"}, {"id", "s"}});
  r = replies(service, 1);
  CHECK(r[9] == json{{"type", "ack"}, {"saved", true}, {"updates", 1}, {"id", "s"}, {"user", "ann"}});
  std::vector<grpo::online::UserEvent> events;
  for (int k = 0; k < 200 && events.empty(); ++k) {
    events = service.take_events();
    if (events.empty()) service.wait(std::chrono::milliseconds(50));
  }
  REQUIRE(events.size() == 1);
  CHECK(events[0].user == "ann");
  CHECK(events[0].event.at("type") == "update");
  CHECK(events[0].event.at("user") == "ann");
  CHECK(events[0].event.at("turns") == 2);

  const auto f = service.finish();
  CHECK(f.replies.empty());
  CHECK(f.failed_checkpoints.empty());
  submit(service, 10, "ann", turn("a3", "hello"));
  r = replies(service, 1);
  CHECK(r[10] == json{{"type", "error"}, {"code", "internal"}, {"message", "the service is stopping"}, {"id", "a3"}, {"user", "ann"}});

  // The states reopen: ann has her update, ben none.
  Service again(service_options(tmp.path()));
  submit(again, 11, "ann", {{"type", "stats"}});
  submit(again, 12, "ben", {{"type", "stats"}});
  r = replies(again, 2);
  CHECK_MESSAGE(r[11].value("updates", -1) == 1, r[11].dump());
  CHECK_MESSAGE(r[12].value("updates", -1) == 0, r[12].dump());
}

TEST_CASE("service: max_users releases the least recently used idle user; a busy one makes a new user wait or be refused") {
  TempDir tmp;
  std::vector<std::string> notices;
  auto so = service_options(tmp.path());
  so.max_users = 1;
  so.admission_wait_s = 0;
  so.on_notice = [&](const std::string& line) { notices.push_back(line); };
  Service service(so);

  // ann holds the one place with a turn waiting for its answer: ben is refused at once.
  submit(service, 1, "ann", turn("a1", "Look, a rainbow!"));
  replies(service, 1);
  submit(service, 2, "ben", turn("b1", "I lost my kite."));
  auto r = replies(service, 1);
  CHECK(r[2].at("code") == "too_many_users");
  CHECK(r[2].at("user") == "ben");
  CHECK(r[2].at("message") ==
        "this server holds 1 users (--max-users) and none was idle (each has requests, turns waiting for answers, or an update)");

  // Answered, ann is idle: ben's request releases her (saved on the saver thread) and loads ben.
  submit(service, 3, "ann", {{"type", "feedback"}, {"id", "a1"}, {"answer", "yes"}});
  replies(service, 1);
  submit(service, 4, "ben", turn("b1", "I lost my kite."));
  r = replies(service, 1);
  CHECK(r[4].at("type") == "decision");
  CHECK(service.held_users() == 1);
  bool released = false;
  for (const auto& n : notices) released = released || n == "releasing user ann (least recently used idle user, --max-users 1)";
  CHECK(released);
  // ann's session ended at her release, with her answer in the log (finish() waits for the saver
  // thread, which may still be closing her state).
  CHECK(service.finish().replies.empty());
  CHECK(grpo::test::of_type(grpo::test::read_jsonl(tmp / "users" / "ann" / "log.jsonl"), "feedback").size() == 1);
  CHECK(grpo::test::of_type(grpo::test::read_jsonl(tmp / "users" / "ann" / "log.jsonl"), "end").size() == 1);
}

TEST_CASE("service: a new user waits for room within admission_wait_s; a state that cannot open is said to every request") {
  TempDir tmp;
  auto so = service_options(tmp.path());
  so.max_users = 1;
  so.admission_wait_s = 60;
  Service service(so);

  submit(service, 1, "ann", turn("a1", "Look, a rainbow!"));
  replies(service, 1);
  submit(service, 2, "ben", turn("b1", "I lost my kite."));
  submit(service, 3, "ben", {{"type", "stats"}});
  CHECK(service.pump().empty());  // ben waits: ann's turn has no answer yet
  CHECK(service.held_users() == 1);
  submit(service, 4, "ann", {{"type", "feedback"}, {"id", "a1"}, {"answer", "no"}});
  auto r = replies(service, 3);  // ann's ack, then ben let in: his turn and stats, in order
  CHECK(r[4].at("type") == "ack");
  CHECK(r[2].at("type") == "decision");
  CHECK(r[3].at("type") == "stats");

  // eve's state directory is a file: her requests get why, and she is not held.
  grpo::test::write_file(tmp / "users" / "eve", "not a directory");
  submit(service, 5, "ben", {{"type", "feedback"}, {"id", "b1"}, {"answer", "yes"}});
  replies(service, 1);
  submit(service, 6, "eve", turn("e1", "hello"));
  submit(service, 7, "eve", {{"type", "stats"}});
  r = replies(service, 2);
  for (const auto t : {6, 7}) {
    CHECK(r[t].at("code") == "internal");
    CHECK(r[t].at("message").get<std::string>().rfind("user state: ", 0) == 0);
    CHECK(r[t].at("user") == "eve");
  }
  CHECK(service.held_users() == 0);  // ben, idle, made room for her; she is not held

  // Requests queued when the service stops are refused, not lost.
  submit(service, 8, "cal", turn("c1", "hi"));
  const auto f = service.finish();
  REQUIRE(f.replies.size() == 1);
  CHECK(f.replies[0].ticket == 8);
  CHECK(f.replies[0].reply.at("message") == "the service is stopping");
}

TEST_CASE("service: options out of range are refused before anything loads") {
  TempDir tmp;
  auto so = service_options(tmp.path());
  so.max_users = 0;
  CHECK_THROWS_WITH_AS(Service{so}, "ServiceOptions::max_users must be at least 1, got 0", std::invalid_argument);
  so = service_options(tmp.path());
  so.online.sync_updates = true;
  CHECK_THROWS_AS(Service{so}, std::invalid_argument);
  so = service_options(tmp.path());
  so.admission_wait_s = -1;
  CHECK_THROWS_AS(Service{so}, std::invalid_argument);
  so = service_options(tmp.path());
  so.state_root.clear();
  CHECK_THROWS_AS(Service{so}, std::invalid_argument);
  CHECK_FALSE(fs::exists(tmp / "users"));
}
