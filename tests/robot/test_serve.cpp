// grpo serve on loopback: a second process, several users with their own states, requests over a
// DEALER socket, update events over SUB, batched pending turns, errors that keep it serving.

#include "robot/robot_test_util.hpp"

#include <grpo/io/curve_certificate.hpp>
#include <grpo/online/shard.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <map>
#include <optional>
#include <set>
#include <tuple>

using namespace grpo;
using grpo::test::TempDir;
using nlohmann::json;

namespace {

struct Client {
  zmq::socket_t dealer, events;
  Client(zmq::context_t& ctx, const std::string& router, const std::string& pub)
      : dealer(ctx, zmq::socket_type::dealer), events(ctx, zmq::socket_type::sub) {
    dealer.set(zmq::sockopt::rcvtimeo, 60000);
    dealer.connect(router);
    events.set(zmq::sockopt::subscribe, "update/");
    events.set(zmq::sockopt::rcvtimeo, 60000);
    events.connect(pub);
  }
  void send(const std::string& text) { dealer.send(zmq::buffer(text), zmq::send_flags::none); }
  void send(const json& j) { send(j.dump()); }
  json receive() {
    zmq::message_t m;
    if (!dealer.recv(m)) throw std::runtime_error("no reply from grpo serve within 60 s");
    return json::parse(m.to_string());
  }
  std::pair<std::string, json> event() {
    zmq::message_t topic, body;
    if (!events.recv(topic) || !events.recv(body)) throw std::runtime_error("no update event within 60 s");
    return {topic.to_string(), json::parse(body.to_string())};
  }
};

json turn(const std::string& user, const std::string& id, const std::string& human) {
  return {{"type", "turn"}, {"user", user}, {"id", id}, {"human", human}, {"robot", "Wow!"}};
}
json feedback(const std::string& user, const std::string& id, bool approved) {
  return {{"type", "feedback"}, {"user", user}, {"id", id}, {"approved", approved}};
}

std::vector<std::string> serve_args(const TempDir& tmp) {
  const auto m = test::test_model_dir();
  return {test::cli(), "serve", "--policy", (m / "policy").string(), "--init-adapters", (m / "grpo").string(),
          "--state-root", (tmp / "root").string(), "--router", "tcp://127.0.0.1:*", "--pub", "tcp://127.0.0.1:*",
          "--batch", "2", "--threads", "1"};
}

}  // namespace

TEST_CASE("grpo serve: two users, their own states and updates, batched turns, errors, restart") {
  TempDir tmp;
  zmq::context_t ctx;
  {
    test::Process server(serve_args(tmp), tmp / "err.txt");
    const auto ready = json::parse(server.read_line());
    REQUIRE(ready["type"] == "ready");
    CHECK(ready["protocol"] == 1);
    Client c(ctx, ready["router"], ready["pub"]);

    // Bad requests get one error each and the server goes on.
    c.send(std::string("{not json"));
    auto e = c.receive();
    CHECK(e["type"] == "error");
    CHECK(e["code"] == "bad_request");
    c.send(json{{"type", "turn"}, {"id", "x1"}, {"human", "hi"}});
    e = c.receive();
    CHECK(e["code"] == "bad_request");
    CHECK(e["id"] == "x1");
    CHECK(e["message"] == "missing \"user\" (grpo serve needs it in every request)");
    c.send(turn("../evil", "x2", "hi"));
    e = c.receive();
    CHECK(e["code"] == "bad_request");
    CHECK(e["message"].get<std::string>().find("bad user name \"../evil\"") == 0);
    CHECK_FALSE(std::filesystem::exists(tmp / "root" / "evil"));
    CHECK_FALSE(std::filesystem::exists(tmp / "evil"));

    // Two turns per user sent at once: each user's are decided in one pass (with the other
    // user's too, when both are loaded by then: below).
    for (const auto& user : {"ann", "ben"}) {
      c.send(turn(user, "t1", "Look, a rainbow!"));
      c.send(turn(user, "t2", "My dog died yesterday."));
    }
    std::map<std::string, std::vector<json>> decisions;
    for (int i = 0; i < 4; ++i) {
      const auto d = c.receive();
      INFO(d.dump());
      REQUIRE(d["type"] == "decision");
      decisions[d["user"]].push_back(d);
    }
    for (const auto& user : {"ann", "ben"}) {
      REQUIRE(decisions[user].size() == 2);
      CHECK(decisions[user][0]["id"] == "t1");  // in order
      CHECK(decisions[user][1]["id"] == "t2");
      CHECK(decisions[user][0]["candidates"].size() == 4);
      CHECK(decisions[user][0]["batch"].get<int>() >= 2);  // both pending turns in one pass
      CHECK(decisions[user][1]["batch"] == decisions[user][0]["batch"]);
      CHECK(decisions[user][0]["policy_step"] == 0);
    }
    // The same turn id is another user's own.
    c.send(turn("ann", "t1", "again"));
    CHECK(c.receive()["code"] == "duplicate_id");
    c.send(feedback("ben", "nope", true));
    e = c.receive();
    CHECK(e["code"] == "unknown_turn");
    CHECK(e["user"] == "ben");

    // Answers: a batch of two per user starts each user's update; the events name the user.
    for (const auto& user : {"ann", "ben"}) {
      c.send(feedback(user, "t1", true));
      c.send(feedback(user, "t2", false));
    }
    std::set<std::string> acked;
    for (int i = 0; i < 4; ++i) {
      const auto a = c.receive();
      REQUIRE(a["type"] == "ack");
      acked.insert(a["user"].get<std::string>() + "/" + a["id"].get<std::string>());
      CHECK(a["rewards"].size() == 4);
    }
    CHECK(acked == std::set<std::string>{"ann/t1", "ann/t2", "ben/t1", "ben/t2"});
    std::set<std::string> updated;
    for (int i = 0; i < 2; ++i) {
      const auto [topic, ev] = c.event();
      CHECK(ev["type"] == "update");
      CHECK(topic == "update/" + ev["user"].get<std::string>() + "/");
      CHECK(ev["step"] == 1);
      CHECK(ev["batch"] == 2);
      updated.insert(ev["user"].get<std::string>());
    }
    CHECK(updated == std::set<std::string>{"ann", "ben"});

    c.send(json{{"type", "stats"}, {"user", "ann"}, {"id", "q"}});
    const auto s = c.receive();
    CHECK(s["type"] == "stats");
    CHECK(s["user"] == "ann");
    CHECK(s["this_session"]["turns"] == 2);
    CHECK(s["this_session"]["approved"] == 1);
    CHECK(s["updates"] == 1);
    c.send(turn("ann", "t3", "Can we play with the ball?"));
    CHECK(c.receive()["policy_step"] == 1);  // decided by ann's updated adapters
    c.send(json{{"type", "save"}, {"user", "ben"}, {"id", "s1"}});
    const auto saved = c.receive();
    CHECK(saved["type"] == "ack");
    CHECK(saved["id"] == "s1");
    CHECK(saved["user"] == "ben");
    CHECK(saved["saved"] == true);

    server.signal(SIGTERM);
    CHECK(server.wait() == 0);
  }
  // Each user has a state directory of their own (and nothing else was made); a restart resumes them.
  std::set<std::string> dirs;
  for (const auto& e : std::filesystem::directory_iterator(tmp / "root" / "users")) dirs.insert(e.path().filename().string());
  CHECK(dirs == std::set<std::string>{"ann", "ben"});
  CHECK(std::distance(std::filesystem::directory_iterator(tmp / "root"), std::filesystem::directory_iterator()) == 1);
  for (const auto& user : {"ann", "ben"}) {
    CHECK(std::filesystem::exists(tmp / "root" / "users" / user / "log.jsonl"));
    CHECK(test::of_type(test::read_jsonl(tmp / "root" / "users" / user / "log.jsonl"), "update").size() == 1);
  }
  test::Process server(serve_args(tmp), tmp / "err2.txt");
  const auto ready = json::parse(server.read_line());
  Client c(ctx, ready["router"], ready["pub"]);
  c.send(json{{"type", "stats"}, {"user", "ann"}});
  const auto s = c.receive();
  CHECK(s["session"] == 2);
  CHECK(s["updates"] == 1);
  CHECK(s["all_sessions"]["turns"] == 3);
  server.signal(SIGTERM);
  CHECK(server.wait() == 0);
}

namespace {

// The sampling generator's state in a user's newest checkpoint.
std::string newest_rng(const std::filesystem::path& state) {
  std::string newest;
  for (const auto& e : std::filesystem::directory_iterator(state))
    if (e.path().filename().string().rfind("checkpoint-", 0) == 0 && e.path().filename().string() > newest)
      newest = e.path().filename().string();
  REQUIRE_FALSE(newest.empty());
  return json::parse(grpo::test::read_file(state / newest / "learner.json")).at("rng").get<std::string>();
}

}  // namespace

TEST_CASE("grpo serve: turns of different users pending together share one pass; a refused turn stays its user's") {
  TempDir tmp;
  zmq::context_t ctx;
  test::Process server(serve_args(tmp), tmp / "err.txt");
  const auto ready = json::parse(server.read_line());
  Client c(ctx, ready["router"], ready["pub"]);
  const std::vector<std::string> users = {"ann", "ben", "cat"};
  for (const auto& user : users) {  // loaded first, so that their turns can meet
    c.send(json{{"type", "stats"}, {"user", user}});
    CHECK(c.receive()["type"] == "stats");
  }
  // Sent back to back, the three users' turns are usually read in one go and decided in one pass;
  // tries make room for a poll that took only some of them (under a sanitizer, beside another
  // test binary on the two cores, 5 tries were once not enough). That pending turns are decided
  // together is tested without the timing in tests/online/test_service.cpp.
  int shared_pass = 0;
  for (int attempt = 1; attempt <= 20 && shared_pass == 0; ++attempt) {
    const auto id = "t" + std::to_string(attempt);
    for (const auto& user : users) c.send(turn(user, id, "Look, a rainbow!"));
    std::map<std::string, json> got;
    for (std::size_t i = 0; i < users.size(); ++i) {
      const auto d = c.receive();
      REQUIRE(d["type"] == "decision");
      CHECK(d["id"] == id);
      got[d["user"]] = d;
    }
    REQUIRE(got.size() == 3);
    if (got["ann"].value("batch", 1) == 3 && got["ben"].value("batch", 1) == 3 && got["cat"].value("batch", 1) == 3)
      shared_pass = attempt;
  }
  REQUIRE(shared_pass > 0);
  const auto shared_id = "t" + std::to_string(shared_pass);
  for (const auto& user : users) {
    bool logged = false;
    for (const auto& r : test::of_type(test::read_jsonl(tmp / "root" / "users" / user / "log.jsonl"), "turn"))
      if (r["id"] == shared_id) logged = r.value("batch", 1) == 3;
    CHECK(logged);
  }
  // ben reuses an id: ben's turn is refused, ann's and cat's are decided (together, when read together).
  c.send(turn("ann", "u1", "My dog died yesterday."));
  c.send(turn("ben", shared_id, "again"));
  c.send(turn("cat", "u1", "My dog died yesterday."));
  std::map<std::string, json> got;
  for (int i = 0; i < 3; ++i) {
    const auto r = c.receive();
    got[r["user"]] = r;
  }
  CHECK(got["ben"]["type"] == "error");
  CHECK(got["ben"]["code"] == "duplicate_id");
  CHECK(got["ann"]["type"] == "decision");
  CHECK(got["cat"]["type"] == "decision");
  CHECK(got["ann"].value("batch", 1) <= 2);
  server.signal(SIGTERM);
  CHECK(server.wait() == 0);
}

TEST_CASE("grpo serve --max-users: the least recently used idle user is released and comes back; seeds per user") {
  TempDir tmp;
  zmq::context_t ctx;
  auto args = serve_args(tmp);
  args.insert(args.end(), {"--max-users", "2", "--admission-wait", "0"});  // refused at once (waiting: below)
  test::Process server(args, tmp / "err.txt");
  const auto ready = json::parse(server.read_line());
  std::set<std::string> keys;
  for (const auto& [k, v] : ready.items()) keys.insert(k);
  CHECK(keys == std::set<std::string>{"type", "protocol", "router", "pub", "state_root"});  // as docs/robot.md says
  Client c(ctx, ready["router"], ready["pub"]);

  // An empty user name is refused, and echoed as it was sent.
  c.send(turn("", "x", "hi"));
  auto e = c.receive();
  CHECK(e["code"] == "bad_request");
  CHECK(e["user"] == "");

  // ann and ben: the same turn and answer each, so their draws differ only by their seeds.
  for (const auto& user : {"ann", "ben"}) {
    c.send(turn(user, "t1", "Look, a rainbow!"));
    REQUIRE(c.receive()["type"] == "decision");
    c.send(feedback(user, "t1", true));
    REQUIRE(c.receive()["type"] == "ack");
    c.send(json{{"type", "save"}, {"user", user}});
    REQUIRE(c.receive()["saved"] == true);
  }
  const auto users = tmp / "root" / "users";
  CHECK(newest_rng(users / "ann") != newest_rng(users / "ben"));  // equal with one seed for all
  // ben has a turn waiting for its answer: not idle. cal takes ann's place (least recently used).
  c.send(turn("ben", "t2", "My dog died yesterday."));
  REQUIRE(c.receive()["type"] == "decision");
  c.send(turn("cal", "t1", "Can we play with the ball?"));
  auto d = c.receive();
  INFO(d.dump());
  CHECK(d["type"] == "decision");
  CHECK(d["user"] == "cal");
  // cal has a turn waiting too now: with ben and cal both busy, a fourth user is refused.
  c.send(turn("dan", "t1", "Hello!"));
  e = c.receive();
  CHECK(e["code"] == "too_many_users");
  CHECK(e["user"] == "dan");
  // ann comes back: cal answers first (one answer: no update starts) and is then the idle one;
  // ann's state reloads as session 2.
  c.send(feedback("cal", "t1", false));
  REQUIRE(c.receive()["type"] == "ack");
  c.send(json{{"type", "stats"}, {"user", "ann"}, {"id", "q"}});
  const auto s = c.receive();
  INFO(s.dump());
  REQUIRE(s["type"] == "stats");
  CHECK(s["session"] == 2);
  CHECK(s["all_sessions"]["turns"] == 1);
  server.signal(SIGTERM);
  const auto summary = json::parse(server.read_line());
  CHECK(summary["type"] == "summary");
  CHECK(summary["stopped"] == true);
  CHECK(summary["refused_connections"] == 0);
  CHECK(server.wait() == 0);

  const auto err = grpo::test::read_file(tmp / "err.txt");
  CHECK(err.find("releasing user ann") != std::string::npos);
  CHECK(err.find("releasing user cal") != std::string::npos);
  CHECK(err.find("releasing user ben") == std::string::npos);  // a turn waits for its answer
}

TEST_CASE("grpo serve with CURVE: an allowed key works, an unknown key gets nothing, a key acts for its own user only") {
  TempDir tmp;
  zmq::context_t ctx;
  // Keys as a user makes them: grpo keygen, the server's pair, ann's and bob's public keys in
  // clients/, and a key nobody allowed.
  for (const char* who : {"server", "clients/ann", "clients/bob", "mallory"})
    REQUIRE(test::run_shell(test::cli() + " keygen --out " + test::quote(tmp / who) + " > /dev/null").exit_code == 0);
  CHECK(test::run_shell(test::cli() + " keygen --out " + test::quote(tmp / "server") + " 2> /dev/null").exit_code != 0);  // never overwritten
  CHECK((std::filesystem::status(tmp / "server.key_secret").permissions() & std::filesystem::perms::others_read) ==
        std::filesystem::perms::none);
  const auto server_key = io::read_curve_certificate((tmp / "server.key").string());
  CHECK(server_key.secret_key.empty());  // the public certificate holds no secret
  // The secret keys stay with their owners; the clients directory holds public certificates only.
  std::filesystem::rename(tmp / "clients" / "ann.key_secret", tmp / "ann.key_secret");
  std::filesystem::rename(tmp / "clients" / "bob.key_secret", tmp / "bob.key_secret");

  auto args = serve_args(tmp);
  args.insert(args.end(), {"--curve-secret", (tmp / "server.key_secret").string(), "--clients", (tmp / "clients").string()});
  test::Process server(args, tmp / "err.txt");
  const auto ready = json::parse(server.read_line());
  REQUIRE(ready["type"] == "ready");
  auto dealer_as = [&](const std::string& key_secret) {
    zmq::socket_t d(ctx, zmq::socket_type::dealer);
    const auto me = io::read_curve_certificate((tmp / key_secret).string());
    d.set(zmq::sockopt::curve_serverkey, server_key.public_key);
    d.set(zmq::sockopt::curve_publickey, me.public_key);
    d.set(zmq::sockopt::curve_secretkey, me.secret_key);
    d.set(zmq::sockopt::linger, 0);
    d.connect(ready["router"].get<std::string>());
    return d;
  };
  auto ask = [](zmq::socket_t& d, const json& j, int timeout_ms) -> std::optional<json> {
    d.set(zmq::sockopt::rcvtimeo, timeout_ms);
    d.send(zmq::buffer(j.dump()), zmq::send_flags::none);
    zmq::message_t m;
    if (!d.recv(m)) return std::nullopt;
    return json::parse(m.to_string());
  };

  auto ann = dealer_as("ann.key_secret");
  const auto d = ask(ann, turn("ann", "t1", "Look at my drawing!"), 60000);
  REQUIRE(d.has_value());
  CHECK((*d)["type"] == "decision");
  const auto ack = ask(ann, feedback("ann", "t1", true), 60000);
  REQUIRE(ack.has_value());
  CHECK((*ack)["type"] == "ack");
  // ann's key cannot act for bob: refused, and nothing of bob's is created.
  const auto other = ask(ann, turn("bob", "t2", "Hi!"), 60000);
  REQUIRE(other.has_value());
  CHECK((*other)["type"] == "error");
  CHECK((*other)["code"] == "forbidden");
  CHECK((*other)["message"] == "this connection's key is user ann's; it cannot act for bob");
  CHECK_FALSE(std::filesystem::exists(tmp / "root" / "users" / "bob"));
  // bob's own key acts for bob.
  auto bob = dealer_as("bob.key_secret");
  const auto b = ask(bob, turn("bob", "b1", "Hello!"), 60000);
  REQUIRE(b.has_value());
  CHECK((*b)["type"] == "decision");
  // A key nobody allowed, and a client without CURVE, get nothing at all.
  auto mallory = dealer_as("mallory.key_secret");
  CHECK_FALSE(ask(mallory, turn("ann", "m1", "Hi!"), 1500).has_value());
  zmq::socket_t plain(ctx, zmq::socket_type::dealer);
  plain.set(zmq::sockopt::linger, 0);
  plain.connect(ready["router"].get<std::string>());
  CHECK_FALSE(ask(plain, turn("ann", "p1", "Hi!"), 1500).has_value());
  // ann's own key with another server's public key: its hello does not decrypt.
  zmq::socket_t misled(ctx, zmq::socket_type::dealer);
  const auto ann_key = io::read_curve_certificate((tmp / "ann.key_secret").string());
  misled.set(zmq::sockopt::curve_serverkey, io::read_curve_certificate((tmp / "mallory.key").string()).public_key);
  misled.set(zmq::sockopt::curve_publickey, ann_key.public_key);
  misled.set(zmq::sockopt::curve_secretkey, ann_key.secret_key);
  misled.set(zmq::sockopt::linger, 0);
  misled.connect(ready["router"].get<std::string>());
  CHECK_FALSE(ask(misled, turn("ann", "x1", "Hi!"), 1500).has_value());

  server.signal(SIGTERM);
  const auto rest = server.read_rest();
  CHECK(server.wait() == 0);
  const auto summary = json::parse(rest.substr(rest.rfind('{')));
  CHECK(summary["type"] == "summary");
  CHECK(summary["forbidden_requests"] == 1);
  CHECK(summary["refused_connections"].get<int>() >= 1);  // mallory (libzmq may retry a handshake)
  const auto err = test::read_file(tmp / "err.txt");
  CHECK(err.find("refused a connection from 127.0.0.1: unknown client key " + io::read_curve_certificate((tmp / "mallory.key").string()).public_key) !=
        std::string::npos);
  CHECK(err.find("refused a request of ann for user bob") != std::string::npos);
  // A handshake that never reached the key check is said too, once (the client without CURVE
  // is said only when the server sees its greeting: that client may see the mismatch first and
  // close the connection, and then never retries).
  const std::string router_ep = ready["router"];
  const std::string misled_line = "grpo serve: a CURVE handshake on the request socket (" + router_ep +
                                  ") failed: a peer's hello does not decrypt: it holds another server key than this one's public key";
  const auto at = err.find(misled_line);
  CHECK(at != std::string::npos);
  CHECK(err.find(misled_line, at + 1) == std::string::npos);  // it retried, said once
  CHECK(summary["failed_handshakes"].get<int>() >= 1);
}

TEST_CASE("grpo serve with CURVE: bad key files are refused at start with one line") {
  TempDir tmp;
  REQUIRE(test::run_shell(test::cli() + " keygen --out " + test::quote(tmp / "server") + " > /dev/null").exit_code == 0);
  REQUIRE(test::run_shell(test::cli() + " keygen --out " + test::quote(tmp / "clients" / "ann") + " > /dev/null").exit_code == 0);
  auto start = [&](const std::string& secret) {
    auto args = serve_args(tmp);
    std::string cmd;
    for (const auto& a : args) cmd += test::quote(a) + " ";
    cmd += "--curve-secret " + test::quote(secret) + " --clients " + test::quote(tmp / "clients") + " < /dev/null > /dev/null 2> " +
           test::quote(tmp / "err.txt");
    const auto rc = test::run_shell(cmd).exit_code;
    return std::make_pair(rc, test::read_file(tmp / "err.txt"));
  };
  auto [rc, err] = start((tmp / "clients" / "ann.key_secret").string());  // a client's secret left in clients/
  CHECK(rc != 0);
  CHECK(err.find("ann.key_secret: a secret key in the clients directory (give it to that client; keep only ann.key here)") !=
        std::string::npos);
  std::filesystem::remove(tmp / "clients" / "ann.key_secret");
  std::tie(rc, err) = start((tmp / "server.key").string());  // the public half given as the secret
  CHECK(rc != 0);
  CHECK(err.find("a public certificate (give the .key_secret file)") != std::string::npos);
  test::write_file(tmp / "clients" / "eve.key", "metadata\ncurve\n    public-key = \"not-a-key\"\n");
  std::tie(rc, err) = start((tmp / "server.key_secret").string());
  CHECK(rc != 0);
  CHECK(err.find("eve.key:3: public-key is not a 40-character Z85 CURVE key") != std::string::npos);
}

TEST_CASE("grpo serve: a policy it cannot load stops it at start with one line, before any socket binds") {
  TempDir tmp;
  std::filesystem::create_directories(tmp / "not-a-policy");
  const auto rc = test::run_shell(test::cli() + " serve --policy " + test::quote(tmp / "not-a-policy") + " --state-root " +
                                  test::quote(tmp / "root") + " --router tcp://127.0.0.1:* --pub tcp://127.0.0.1:* < /dev/null > " +
                                  test::quote(tmp / "out.txt") + " 2> " + test::quote(tmp / "err.txt"));
  CHECK(rc.exit_code != 0);
  CHECK(test::read_file(tmp / "out.txt").empty());  // no ready line: nothing was bound
  const auto err = test::read_file(tmp / "err.txt");
  CHECK(err == "grpo: error: policy directory " + (tmp / "not-a-policy").string() + " has no config.json\n");
}

TEST_CASE("grpo serve --admission-wait: a new user waits for a held user to become idle, others are served; past the wait, refused") {
  TempDir tmp;
  zmq::context_t ctx;
  auto args = serve_args(tmp);
  args.insert(args.end(), {"--max-users", "1", "--admission-wait", "3"});
  test::Process server(args, tmp / "err.txt");
  const auto ready = json::parse(server.read_line());
  Client c(ctx, ready["router"], ready["pub"]);
  Client other(ctx, ready["router"], ready["pub"]);
  const auto answer_within = [](Client& client, int ms) -> std::optional<json> {
    client.dealer.set(zmq::sockopt::rcvtimeo, ms);
    zmq::message_t m;
    const bool got = client.dealer.recv(m).has_value();
    client.dealer.set(zmq::sockopt::rcvtimeo, 60000);
    if (!got) return std::nullopt;
    return json::parse(m.to_string());
  };

  // ann holds the one place and has a turn waiting for its answer: not idle.
  c.send(turn("ann", "t1", "Look, a rainbow!"));
  REQUIRE(c.receive()["type"] == "decision");
  // ben's turn waits (no reply), and ann is served meanwhile.
  other.send(turn("ben", "t1", "Can we play with the ball?"));
  CHECK_FALSE(answer_within(other, 700).has_value());
  c.send(json{{"type", "stats"}, {"user", "ann"}, {"id", "q"}});
  CHECK(c.receive()["type"] == "stats");
  // ann answers (one answer, no update): idle, released; ben is loaded and decided.
  c.send(feedback("ann", "t1", true));
  CHECK(c.receive()["type"] == "ack");
  const auto d = other.receive();
  INFO(d.dump());
  CHECK(d["type"] == "decision");
  CHECK(d["user"] == "ben");
  CHECK(d["id"] == "t1");

  // Now ben holds it with a turn waiting: cal waits 3 s, then is refused, naming the wait.
  const auto t0 = std::chrono::steady_clock::now();
  c.send(turn("cal", "t1", "Hello!"));
  const auto e = c.receive();
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  INFO(e.dump());
  CHECK(e["code"] == "too_many_users");
  CHECK(e["user"] == "cal");
  CHECK(e["message"].get<std::string>().find("none was idle for 3.") != std::string::npos);
  CHECK(waited >= 2.9);
  CHECK(waited < 20);
  // ben is still served, and ann's answered turn is in her log.
  other.send(feedback("ben", "t1", true));
  CHECK(other.receive()["type"] == "ack");
  server.signal(SIGTERM);
  CHECK(server.wait() == 0);
  CHECK(test::read_file(tmp / "root" / "users" / "ann" / "log.jsonl").find("\"feedback\"") != std::string::npos);
}

namespace {
// grpo load on the test model with `options`, its figures to TMP/load.json, stdout and stderr to
// TMP/out.txt and TMP/err.txt, its state root TMP/root.
test::RunResult run_load(const TempDir& tmp, const std::string& options) {
  const auto m = test::test_model_dir();
  return test::run_shell(test::cli() + " load " + options + " --threads 1 --policy " + test::quote(m / "policy") +
                         " --init-adapters " + test::quote(m / "grpo") + " --data " + test::quote(m / "data" / "grpo.jsonl") +
                         " --state " + test::quote(tmp / "root") + " --json " + test::quote(tmp / "load.json") + " > " +
                         test::quote(tmp / "out.txt") + " 2> " + test::quote(tmp / "err.txt"));
}
}  // namespace

TEST_CASE("grpo load --serve: more users than --max-users, each released and loaded again, every turn logged") {
  // No update runs (batch 100): a user is released only when idle; a third user whose turn finds
  // both held users busy waits for one of them (--admission-wait), so no request is refused.
  TempDir tmp;
  const auto rc = run_load(tmp, "--serve --users 3 --max-users 2 --turns 12 --batch 100");
  const auto err = test::read_file(tmp / "err.txt");
  REQUIRE_MESSAGE(rc.exit_code == 0, err);
  const auto j = json::parse(test::read_file(tmp / "load.json"));
  CHECK(j["users"] == 3);
  CHECK(j["max_users"] == 2);
  CHECK(j["decided"] == 12);
  CHECK(j["errors"] == 0);
  CHECK(j["error_codes"].empty());
  CHECK(j["logged_turns"] == 12);
  CHECK(j["exit_status"] == 0);
  CHECK(j["rss_mb"].size() >= 2);
  // Three users taking turns in two places: every turn of a third user released one.
  CHECK(err.find("releasing user user0 (least recently used idle user, --max-users 2)") != std::string::npos);
  for (const char* u : {"user0", "user1", "user2"}) CHECK(std::filesystem::exists(tmp / "root" / "users" / u / "log.jsonl"));
  CHECK(test::read_file(tmp / "out.txt").find("every turn logged: yes (12)") != std::string::npos);
}

TEST_CASE("grpo load --serve --concurrent: every user a client of their own, every turn logged, the figures written") {
  TempDir tmp;
  const auto m = test::test_model_dir();
  const auto rc = run_load(tmp, "--serve --concurrent --users 3 --turns 20 --batch 4 --answer-delay 10");
  REQUIRE_MESSAGE(rc.exit_code == 0, test::read_file(tmp / "err.txt"));
  const auto j = json::parse(test::read_file(tmp / "load.json"));
  CHECK(j["concurrent"] == true);
  CHECK(j["users"] == 3);
  CHECK(j["decided"] == 20);
  CHECK(j["errors"] == 0);
  CHECK(j["logged_turns"] == 20);
  CHECK(j["exit_status"] == 0);
  CHECK(j["decisions_per_s"].get<double>() > 0);
  CHECK(j["timed_seconds"].get<double>() >= 6 * 0.010);  // each user waited 10 ms before each of their 6 or 7 answers
  CHECK(j["pass_turns"]["max"].get<int>() >= 1);
  CHECK(j["pass_turns"]["max"].get<int>() <= 3);  // one turn pending per user at a time
  CHECK(j["round_trip_p99_ms_per_user"]["worst"].get<double>() >= j["round_trip_p99_ms_per_user"]["median"].get<double>());
  // 20 turns over 3 users: 7, 7 and 6, each user's in their own log.
  const std::vector<std::size_t> expected = {7, 7, 6};
  for (int u = 0; u < 3; ++u) {
    const auto log = tmp / "root" / "users" / ("user" + std::to_string(u)) / "log.jsonl";
    CHECK(test::of_type(test::read_jsonl(log), "turn").size() == expected[static_cast<std::size_t>(u)]);
    CHECK(test::of_type(test::read_jsonl(log), "feedback").size() == expected[static_cast<std::size_t>(u)]);
  }
  CHECK(test::read_file(tmp / "out.txt").find("3 user(s), a client each") != std::string::npos);
  CHECK(test::run_shell(test::cli() + " load --concurrent --policy " + test::quote(m / "policy") + " --data " +
                        test::quote(m / "data" / "grpo.jsonl") + " --state " + test::quote(tmp / "x") + " 2>/dev/null")
            .exit_code != 0);  // --concurrent needs --serve
}

TEST_CASE("grpo route: two grpo serve instances behind one endpoint, each user at user_shard's; a state moves with its directory") {
  TempDir tmp;
  zmq::context_t ctx;
  auto serve_at = [&](const std::string& root) {
    auto args = serve_args(tmp);
    *(std::find(args.begin(), args.end(), "--state-root") + 1) = (tmp / root).string();
    return args;
  };
  const std::vector<std::string> users = {"user0", "user1", "ann", "ben"};
  REQUIRE(online::user_shard("user0", 2) == 0);  // two users on each instance
  REQUIRE(online::user_shard("user1", 2) == 0);
  REQUIRE(online::user_shard("ann", 2) == 1);
  REQUIRE(online::user_shard("ben", 2) == 1);
  {
    test::Process a(serve_at("a"), tmp / "a.err"), b(serve_at("b"), tmp / "b.err");
    const auto ready_a = json::parse(a.read_line()), ready_b = json::parse(b.read_line());
    test::Process route({test::cli(), "route", "--shard", ready_a["router"].get<std::string>() + "," + ready_a["pub"].get<std::string>(),
                         "--shard", ready_b["router"].get<std::string>() + "," + ready_b["pub"].get<std::string>(), "--listen",
                         "tcp://127.0.0.1:*", "--events", "tcp://127.0.0.1:*"},
                        tmp / "route.err");
    const auto ready = json::parse(route.read_line());
    CHECK(ready["type"] == "ready");
    CHECK(ready["protocol"] == 1);
    CHECK(ready["shards"] == 2);
    Client c(ctx, ready["router"], ready["pub"]);

    for (const auto& user : users) {  // each user's state loads on their instance
      c.send(json{{"type", "stats"}, {"user", user}});
      const auto s = c.receive();
      CHECK(s["type"] == "stats");
      CHECK(s["user"] == user);
    }
    for (const auto& user : users) {
      c.send(turn(user, "t1", "Look, a rainbow!"));
      c.send(turn(user, "t2", "My dog died yesterday."));
    }
    std::map<std::string, int> decided;
    for (int i = 0; i < 8; ++i) {
      const auto d = c.receive();
      REQUIRE(d["type"] == "decision");
      ++decided[d["user"]];
    }
    for (const auto& user : users) CHECK(decided[user] == 2);
    for (const auto& user : users) {  // two answers: each user's update (--batch 2), its event through the route
      c.send(feedback(user, "t1", true));
      c.send(feedback(user, "t2", false));
    }
    for (int i = 0; i < 8; ++i) CHECK(c.receive()["type"] == "ack");
    std::set<std::string> updated;
    for (int i = 0; i < 4; ++i) {
      const auto [topic, ev] = c.event();
      CHECK(ev["type"] == "update");
      updated.insert(ev["user"].get<std::string>());
    }
    CHECK(updated == std::set<std::string>(users.begin(), users.end()));
    // A request without a user is answered by the route itself, as grpo serve would.
    c.send(json{{"type", "turn"}, {"id", "x1"}, {"human", "hi"}});
    auto e = c.receive();
    CHECK(e["code"] == "bad_request");
    CHECK(e["id"] == "x1");
    CHECK(e["message"] == "missing \"user\" (grpo serve needs it in every request)");
    c.send(std::string("{not json"));
    e = c.receive();
    CHECK(e["code"] == "bad_request");
    CHECK(e["message"].get<std::string>().rfind("not valid JSON", 0) == 0);
    // A REQ client (its empty delimiter frame) gets its reply through the route too.
    zmq::socket_t req(ctx, zmq::socket_type::req);
    req.set(zmq::sockopt::rcvtimeo, 60000);
    req.connect(ready["router"].get<std::string>());
    const auto stats = json{{"type", "stats"}, {"user", "ann"}, {"id", "q"}}.dump();
    req.send(zmq::buffer(stats), zmq::send_flags::none);
    zmq::message_t answer;
    REQUIRE(req.recv(answer));
    const auto s = json::parse(answer.to_string());
    CHECK(s["type"] == "stats");
    CHECK(s["id"] == "q");
    CHECK(s["updates"] == 1);

    route.signal(SIGTERM);
    CHECK(json::parse(route.read_line())["forwarded"] == 4 + 8 + 8 + 1);
    CHECK(route.wait() == 0);
    a.signal(SIGTERM);
    b.signal(SIGTERM);
    CHECK(a.wait() == 0);
    CHECK(b.wait() == 0);
  }
  // Each user's state is on their own instance only.
  auto users_of = [&](const std::string& root) {
    std::set<std::string> names;
    for (const auto& e : std::filesystem::directory_iterator(tmp / root / "users")) names.insert(e.path().filename().string());
    return names;
  };
  CHECK(users_of("a") == std::set<std::string>{"user0", "user1"});
  CHECK(users_of("b") == std::set<std::string>{"ann", "ben"});

  // ann moves to instance a with a copy of her directory (a third instance added, or a rebalance):
  // she resumes there with her update and her turns.
  std::filesystem::copy(tmp / "b" / "users" / "ann", tmp / "a" / "users" / "ann", std::filesystem::copy_options::recursive);
  test::Process a(serve_at("a"), tmp / "a2.err");
  const auto ready = json::parse(a.read_line());
  Client c(ctx, ready["router"], ready["pub"]);
  c.send(json{{"type", "stats"}, {"user", "ann"}});
  const auto s = c.receive();
  CHECK(s["session"] == 2);
  CHECK(s["updates"] == 1);
  CHECK(s["all_sessions"]["turns"] == 2);
  CHECK(s["all_sessions"]["answered"] == 2);
  a.signal(SIGTERM);
  CHECK(a.wait() == 0);
}

TEST_CASE("grpo route: an instance that is down never holds up the others; past its queue, overloaded at once") {
  TempDir tmp;
  zmq::context_t ctx;
  auto args = serve_args(tmp);
  test::Process a(args, tmp / "a.err");
  const auto ready_a = json::parse(a.read_line());
  // Instance 1 is a port nobody listens on (bound and closed by this process: free, not listening).
  std::string down;
  {
    zmq::socket_t probe(ctx, zmq::socket_type::router);
    probe.bind("tcp://127.0.0.1:*");
    down = probe.get(zmq::sockopt::last_endpoint);
  }
  REQUIRE(online::user_shard("user0", 2) == 0);
  REQUIRE(online::user_shard("ann", 2) == 1);
  test::Process route({test::cli(), "route", "--shard", ready_a["router"].get<std::string>() + "," + ready_a["pub"].get<std::string>(),
                       "--shard", down + "," + down, "--listen", "tcp://127.0.0.1:*", "--events", "tcp://127.0.0.1:*"},
                      tmp / "route.err");
  const auto ready = json::parse(route.read_line());
  Client c(ctx, ready["router"], ready["pub"]);
  // At least 1000 of ann's requests wait in the route's queue to instance 1 (ZeroMQ's high-water
  // mark), then the next ones are refused at once.
  constexpr int kSent = 3000;
  for (int i = 0; i < kSent; ++i) c.send(json{{"type", "stats"}, {"user", "ann"}, {"id", "s" + std::to_string(i)}});
  const auto refused = c.receive();
  CHECK(refused["code"] == "overloaded");
  CHECK(refused["user"] == "ann");
  CHECK(std::stoi(refused["id"].get<std::string>().substr(1)) >= 1000);
  CHECK(refused["message"].get<std::string>().find("instance 1 (" + down + ") is not taking requests") == 0);
  // user0's instance is served meanwhile (its reply after the rest of ann's refusals).
  c.send(json{{"type", "stats"}, {"user", "user0"}, {"id", "u"}});
  auto s = json::object();
  for (int i = 0; i <= kSent && s.value("id", "") != "u"; ++i) s = c.receive();
  CHECK(s["type"] == "stats");
  CHECK(s["id"] == "u");
  route.signal(SIGTERM);
  CHECK(route.wait() == 0);
  a.signal(SIGTERM);
  CHECK(a.wait() == 0);
}
