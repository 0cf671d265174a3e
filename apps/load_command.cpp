// grpo load: a load test of the online loop. Drives `grpo online --mode jsonl` (a child process,
// exactly as a robot stack would), or with --serve `grpo serve` over loopback ZeroMQ with --users
// users taking turns, with N turns and their answers, and reports whether memory stays flat
// (resident size at the start, every 1000 turns, at the end), whether decisions wait for updates
// (decision latency, median and p99, for decisions made while an update ran and for the others),
// and whether every turn reached the log. With --serve --concurrent every user is a client of its
// own (a socket and a thread) that sends its next turn at its own pace and answers after a delay,
// as people at several robots do: the decisions per second, the latencies per user and how many
// turns shared a pass (docs/performance.md "Many users in one process"). docs/reliability.md.

#include "commands.hpp"

#include <grpo/io/child_process.hpp>
#include <grpo/data/dialogue.hpp>
#include <grpo/data/labels.hpp>
#include <grpo/data/percentiles.hpp>
#include <grpo/online/protocol_child.hpp>

#include <zmq.hpp>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <csignal>
#include <cstdlib>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <iostream>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

namespace fs = std::filesystem;

namespace grpo::apps {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct LoadArgs {
  std::string policy, init_adapters, state, data, json_out;
  int turns = 10000, batch = 8, max_update_batch = 0, threads = 0, users = 2, max_users = 0;
  double rate = 0;  // turns per second (all users together); 0 = each turn as soon as the last is answered
  bool serve = false;
  bool concurrent = false;   // --serve: one client (socket, thread) per user
  int max_batch = 0;         // --serve: its --max-batch (0 = its default)
  double answer_delay_ms = 0; // --concurrent: a user answers this long after the decision came
};

// The process under load: requests out, replies and update events back, one JSON object each.
class Driver {
 public:
  virtual ~Driver() = default;
  virtual void send(const json& request) = 0;
  virtual json receive() = 0;  // the next reply or event
  virtual pid_t pid() const = 0;
  virtual int finish(json& summary) = 0;  // ends the run; the exit status
};

// grpo online --mode jsonl on pipes.
class OnlineDriver : public Driver {
 public:
  explicit OnlineDriver(const std::vector<std::string>& argv) : child_(argv) {}
  void send(const json& r) override { child_.send(r); }
  json receive() override { return child_.receive(); }
  pid_t pid() const override { return child_.pid(); }
  int finish(json& summary) override {
    child_.close_input();
    for (;;) {
      auto j = child_.receive();
      if (j.value("type", "") == "summary") {
        summary = j;
        break;
      }
    }
    return child_.wait();
  }

 private:
  online::ProtocolChild child_;
};

// grpo serve on loopback: a DEALER for requests, a SUB for update events.
class ServeDriver : public Driver {
 public:
  explicit ServeDriver(const std::vector<std::string>& argv)
      : child_(argv), dealer_(ctx_, zmq::socket_type::dealer), events_(ctx_, zmq::socket_type::sub) {
    ready_ = child_.receive();
    if (ready_.value("type", "") != "ready") throw std::runtime_error("grpo serve did not start: " + ready_.dump());
    dealer_.set(zmq::sockopt::linger, 0);
    events_.set(zmq::sockopt::linger, 0);
    events_.set(zmq::sockopt::subscribe, "update/");
    dealer_.connect(ready_["router"].get<std::string>());
    events_.connect(ready_["pub"].get<std::string>());
  }
  const json& ready() const { return ready_; }
  void send(const json& r) override {
    const auto text = r.dump();
    dealer_.send(zmq::buffer(text), zmq::send_flags::none);
  }
  json receive() override {
    for (;;) {
      zmq::pollitem_t items[] = {{dealer_.handle(), 0, ZMQ_POLLIN, 0}, {events_.handle(), 0, ZMQ_POLLIN, 0}};
      zmq::poll(items, 2, std::chrono::milliseconds(60000));
      zmq::message_t m;
      if (items[1].revents & ZMQ_POLLIN) {  // [topic, event]
        zmq::message_t body;
        if (events_.recv(m, zmq::recv_flags::dontwait) && events_.recv(body, zmq::recv_flags::dontwait))
          return json::parse(body.to_string());
      }
      if ((items[0].revents & ZMQ_POLLIN) && dealer_.recv(m, zmq::recv_flags::dontwait)) return json::parse(m.to_string());
      if (!(items[0].revents & ZMQ_POLLIN) && !(items[1].revents & ZMQ_POLLIN))
        throw std::runtime_error("grpo serve did not answer within 60 s");
    }
  }
  // The next update event within timeout_ms, if one comes (--concurrent: the users' replies go to
  // their own sockets, this one's only to the events).
  std::optional<json> next_event(int timeout_ms) {
    zmq::pollitem_t items[] = {{events_.handle(), 0, ZMQ_POLLIN, 0}};
    zmq::poll(items, 1, std::chrono::milliseconds(timeout_ms));
    zmq::message_t topic, body;
    if ((items[0].revents & ZMQ_POLLIN) && events_.recv(topic, zmq::recv_flags::dontwait) &&
        events_.recv(body, zmq::recv_flags::dontwait))
      return json::parse(body.to_string());
    return std::nullopt;
  }
  zmq::context_t& context() { return ctx_; }
  pid_t pid() const override { return child_.pid(); }
  int finish(json& summary) override {
    ::kill(child_.pid(), SIGTERM);  // grpo serve: finish every user's update, checkpoint, exit
    summary = child_.receive();
    child_.close_input();
    return child_.wait();
  }

 private:
  online::ProtocolChild child_;
  zmq::context_t ctx_;
  zmq::socket_t dealer_, events_;
  json ready_;
};

long resident_kb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

// The q-quantile by nearest rank (grpo/data/percentiles.hpp); 0 for no sample.
double percentile(std::vector<double> v, double q) { return data::percentile(std::move(v), 100 * q).value_or(0.0); }

struct Decided {
  double at_ms, latency_ms, round_trip_ms;
  std::int64_t pass_turns;  // turns that shared its pass ("batch"; 1 when absent)
  int user;
};

// What a run saw: decisions, update events, errors, resident sizes.
struct Tally {
  std::vector<Decided> decided;
  std::vector<std::pair<double, double>> update_spans;  // [start, end] in ms since the start
  std::int64_t largest_batch = 0, applied = 0;          // over the updates (all users)
  std::int64_t errors = 0, approved = 0;
  std::map<std::string, std::pair<std::int64_t, std::string>> error_codes;  // code -> (count, first message)
  std::vector<std::pair<int, long>> rss;                                    // (turns done, KB)

  void update(const json& j, double end_ms) {
    update_spans.emplace_back(end_ms - j.value("ms", 0.0), end_ms);
    if (j.value("discarded", false)) return;  // a discarded update applied nothing
    largest_batch = std::max(largest_batch, j.value("batch", std::int64_t{0}));
    applied += j.value("batch", std::int64_t{0});
  }
  void error(const json& j) {
    ++errors;
    auto& e = error_codes[j.value("code", "?")];
    if (e.first++ == 0) e.second = j.value("message", "");
  }
  void merge(Tally&& other) {
    decided.insert(decided.end(), other.decided.begin(), other.decided.end());
    errors += other.errors;
    approved += other.approved;
    for (auto& [code, e] : other.error_codes) {
      auto& mine = error_codes[code];
      if (mine.first == 0) mine.second = e.second;
      mine.first += e.first;
    }
  }
};

// Turn i of the run (record i of the data, cycled; id L<i>) and its answer through `exchange` (a
// request out, its reply back), user `user` of grpo serve (< 0: grpo online, no "user"), the
// decision recorded in `tally`; the answer is yes when the shown emotion is the record's, given
// after `answer_delay_ms`. Returns whether the turn was decided.
bool one_turn(int i, int user, const std::vector<data::DialogueRecord>& records, const std::vector<std::string>& label_names,
              double answer_delay_ms, const std::function<json(const json&)>& exchange, const std::function<double()>& now_ms,
              Tally& tally) {
  const auto& r = records[static_cast<std::size_t>(i) % records.size()];
  const auto id = "L" + std::to_string(i);
  json turn = {{"type", "turn"}, {"id", id}, {"human", r.human}, {"robot", r.robot}};
  json answer = {{"type", "feedback"}, {"id", id}};
  if (user >= 0) turn["user"] = answer["user"] = "user" + std::to_string(user);
  const double sent = now_ms();
  const auto d = exchange(turn);
  if (d.value("type", "") != "decision") return false;
  tally.decided.push_back({now_ms(), d["latency_ms"].get<double>(), now_ms() - sent, d.value("batch", std::int64_t{1}), std::max(user, 0)});
  const bool yes = d["emotion"].get<std::string>() == label_names[static_cast<std::size_t>(r.emotion)];
  tally.approved += yes ? 1 : 0;
  answer["approved"] = yes;
  if (answer_delay_ms > 0) std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(answer_delay_ms));
  exchange(answer);
  return true;
}

// --serve --concurrent: every user a client of their own (a DEALER and a thread): each user's
// state is loaded first (a stats request), then, once all are, each sends its turns (records
// i = k * users + u, so the run's records are the sequential run's) at --rate / users turns a
// second (0: the next as soon as the last answer is acknowledged) and answers each decision after
// --answer-delay ms. The update events are read here meanwhile. Returns when the clock started.
double drive_concurrent(const LoadArgs& a, ServeDriver& serve, const std::vector<data::DialogueRecord>& records,
                        const std::vector<std::string>& label_names, int users, const std::function<double()>& now_ms,
                        Tally& tally) {
  const auto router = serve.ready()["router"].get<std::string>();
  std::vector<Tally> per_user(static_cast<std::size_t>(users));
  std::vector<std::exception_ptr> failed(static_cast<std::size_t>(users));
  std::mutex m;
  std::condition_variable cv;
  int loaded = 0, done = 0;
  bool go = false;
  double start_ms = 0;
  std::atomic<std::int64_t> decisions{0};
  const double per_user_rate = a.rate / users;
  auto user_loop = [&](int u) {
    const auto user = "user" + std::to_string(u);
    auto& mine = per_user[static_cast<std::size_t>(u)];
    std::optional<zmq::socket_t> dealer;
    const std::function<json(const json&)> exchange = [&](const json& request) {
      const auto text = request.dump();
      dealer->send(zmq::buffer(text), zmq::send_flags::none);
      zmq::message_t reply;
      if (!dealer->recv(reply)) throw std::runtime_error("grpo serve did not answer " + user + " within 60 s");
      auto j = json::parse(reply.to_string());
      if (j.value("type", "") == "error") mine.error(j);
      return j;
    };
    bool counted = false;  // in `loaded`
    try {
      dealer.emplace(serve.context(), zmq::socket_type::dealer);
      dealer->set(zmq::sockopt::linger, 0);
      dealer->set(zmq::sockopt::rcvtimeo, 60000);
      dealer->connect(router);
      exchange({{"type", "stats"}, {"user", user}});
      {
        std::unique_lock<std::mutex> lock(m);
        ++loaded;
        counted = true;
        cv.notify_all();
        cv.wait(lock, [&] { return go; });
      }
      const auto start = Clock::now();
      const int n = a.turns / users + (u < a.turns % users ? 1 : 0);
      for (int k = 0; k < n; ++k) {
        if (per_user_rate > 0)
          std::this_thread::sleep_until(start + std::chrono::duration_cast<Clock::duration>(
                                                    std::chrono::duration<double>(static_cast<double>(k) / per_user_rate)));
        if (one_turn(k * users + u, u, records, label_names, a.answer_delay_ms, exchange, now_ms, mine)) ++decisions;
      }
    } catch (...) {
      failed[static_cast<std::size_t>(u)] = std::current_exception();
    }
    std::lock_guard<std::mutex> lock(m);
    if (!counted) ++loaded;  // a user who failed before loading never holds the others
    ++done;
    cv.notify_all();
  };
  std::vector<std::thread> threads;
  // Whatever happens here, the users are let go and joined before this returns or throws.
  struct JoinAll {
    std::vector<std::thread>& threads;
    std::mutex& m;
    std::condition_variable& cv;
    bool& go;
    ~JoinAll() {
      {
        std::lock_guard<std::mutex> lock(m);
        go = true;
      }
      cv.notify_all();
      for (auto& t : threads)
        if (t.joinable()) t.join();
    }
  } join_all{threads, m, cv, go};
  for (int u = 0; u < users; ++u) threads.emplace_back(user_loop, u);
  {
    std::unique_lock<std::mutex> lock(m);
    while (loaded < users) {
      lock.unlock();
      while (const auto e = serve.next_event(0)) tally.update(*e, now_ms());
      lock.lock();
      cv.wait_for(lock, std::chrono::milliseconds(20), [&] { return loaded >= users; });
    }
    go = true;
    start_ms = now_ms();
    cv.notify_all();
  }
  std::int64_t next_rss = 1000;
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(m);
      if (done == users) break;
    }
    if (const auto e = serve.next_event(20)) tally.update(*e, now_ms());
    if (decisions >= next_rss) {
      tally.rss.emplace_back(static_cast<int>(next_rss), resident_kb(serve.pid()));
      next_rss += 1000;
    }
  }
  for (auto& t : threads) t.join();
  while (const auto e = serve.next_event(0)) tally.update(*e, now_ms());
  for (auto& f : failed)
    if (f) std::rethrow_exception(f);
  for (auto& t : per_user) tally.merge(std::move(t));
  return start_ms;
}

void run_load(const LoadArgs& a) {
  const auto labels_path = fs::path(a.policy) / "labels.json";
  const auto labels = fs::exists(labels_path) ? data::LabelSet::load(labels_path.string()) : data::LabelSet::paper_default();
  const auto records = data::read_dialogues(a.data, labels);
  if (records.empty()) throw std::runtime_error(a.data + ": no dialogue records");

  if (!a.serve && a.max_users > 0) throw std::invalid_argument("--max-users needs --serve");
  if (!a.serve && a.concurrent) throw std::invalid_argument("--concurrent needs --serve");
  if (!a.serve && a.max_batch > 0) throw std::invalid_argument("--max-batch needs --serve");
  if (!a.concurrent && a.answer_delay_ms > 0) throw std::invalid_argument("--answer-delay needs --concurrent");
  std::vector<std::string> argv;
  if (a.serve) {
    argv = {io::current_executable_path(), "serve", "--policy", a.policy, "--state-root", a.state, "--router", "tcp://127.0.0.1:*",
            "--pub", "tcp://127.0.0.1:*"};
    if (a.max_users > 0) argv.insert(argv.end(), {"--max-users", std::to_string(a.max_users)});
    if (a.max_batch > 0) argv.insert(argv.end(), {"--max-batch", std::to_string(a.max_batch)});
  } else {
    argv = {io::current_executable_path(), "online", "--policy", a.policy, "--state", a.state, "--mode", "jsonl"};
  }
  argv.insert(argv.end(), {"--batch", std::to_string(a.batch), "--max-update-batch", std::to_string(a.max_update_batch), "--threads",
                           std::to_string(a.threads)});
  if (!a.init_adapters.empty()) argv.insert(argv.end(), {"--init-adapters", a.init_adapters});
  const auto t0 = Clock::now();
  const auto now_ms = [&] { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); };
  std::unique_ptr<Driver> online;
  std::int64_t session = 1;
  if (a.serve) {
    online = std::make_unique<ServeDriver>(argv);
  } else {
    online = std::make_unique<OnlineDriver>(argv);
    const auto ready = online->receive();
    if (ready.value("type", "") != "ready") throw std::runtime_error("grpo online did not start: " + ready.dump());
    session = ready["session"].get<std::int64_t>();
  }
  const int users = a.serve ? a.users : 1;
  const auto user_of = [&](int i) { return "user" + std::to_string(i % users); };
  const auto labels_names = [&] {
    std::vector<std::string> v;
    for (std::size_t k = 0; k < labels.size(); ++k) v.push_back(labels.display(k));
    return v;
  }();

  Tally tally;
  tally.rss.emplace_back(0, resident_kb(online->pid()));
  double run_start_ms = 0;  // --concurrent: the clock starts once every user is loaded
  if (a.concurrent) {
    auto& serve = static_cast<ServeDriver&>(*online);
    run_start_ms = drive_concurrent(a, serve, records, labels_names, users, now_ms, tally);
  } else {
    // A request out, then lines until its reply; update events on the way are kept.
    const std::function<json(const json&)> exchange = [&](const json& request) {
      online->send(request);
      for (;;) {
        auto j = online->receive();
        const auto type = j.value("type", "");
        if (type == "update") {
          tally.update(j, now_ms());
          continue;
        }
        if (type == "error") tally.error(j);
        return j;
      }
    };
    const auto paced_start = Clock::now();
    run_start_ms = now_ms();  // after the start (and the ready line)
    for (int i = 0; i < a.turns; ++i) {
      if (a.rate > 0)
        std::this_thread::sleep_until(paced_start + std::chrono::duration_cast<Clock::duration>(
                                                        std::chrono::duration<double>(static_cast<double>(i) / a.rate)));
      one_turn(i, a.serve ? i % users : -1, records, labels_names, 0, exchange, now_ms, tally);
      if ((i + 1) % 1000 == 0) tally.rss.emplace_back(i + 1, resident_kb(online->pid()));
    }
  }
  tally.rss.emplace_back(a.turns, resident_kb(online->pid()));
  const double run_end_ms = now_ms();
  json summary;
  const int status = online->finish(summary);
  const auto& decided = tally.decided;
  const auto& update_spans = tally.update_spans;
  const auto& rss = tally.rss;
  const auto errors = tally.errors, approved = tally.approved, largest_batch = tally.largest_batch, applied = tally.applied;
  const auto& error_codes = tally.error_codes;

  std::vector<double> during, outside, rt_during, rt_outside;
  for (const auto& d : decided) {
    const double start = d.at_ms - d.round_trip_ms;
    bool overlaps = false;
    for (const auto& [s, e] : update_spans) overlaps |= s < d.at_ms && e > start;
    (overlaps ? during : outside).push_back(d.latency_ms);
    (overlaps ? rt_during : rt_outside).push_back(d.round_trip_ms);
  }
  std::int64_t logged = 0;
  const auto count_turns = [&](const fs::path& log_path, std::int64_t of_session) {
    std::ifstream log(log_path);
    for (std::string line; std::getline(log, line);) {
      const auto j = json::parse(line, nullptr, false);
      if (j.is_object() && j.value("type", "") == "turn" && (of_session == 0 || j.value("session", std::int64_t{0}) == of_session)) ++logged;
    }
  };
  if (a.serve)  // a fresh state root: every user's log holds this run's turns only
    for (int u = 0; u < users; ++u) count_turns(fs::path(a.state) / "users" / user_of(u) / "log.jsonl", 0);
  else
    count_turns(fs::path(a.state) / "log.jsonl", session);
  // Throughput over the timed part, how many turns shared a pass, and each user's own tail.
  const double timed_s = (run_end_ms - run_start_ms) / 1000;
  double pass_sum = 0;
  std::int64_t pass_max = 0;
  std::map<int, std::vector<double>> rt_of_user;
  for (const auto& d : decided) {
    pass_sum += static_cast<double>(d.pass_turns);
    pass_max = std::max(pass_max, d.pass_turns);
    rt_of_user[d.user].push_back(d.round_trip_ms);
  }
  std::vector<double> user_p99;
  for (auto& [u, v] : rt_of_user) user_p99.push_back(percentile(v, 0.99));
  const double pass_mean = decided.empty() ? 0.0 : pass_sum / static_cast<double>(decided.size());
  const double per_s = timed_s > 0 ? static_cast<double>(decided.size()) / timed_s : 0.0;
  json out = {{"process", a.serve ? "grpo serve" : "grpo online"}, {"users", users}, {"concurrent", a.concurrent}, {"max_batch", a.max_batch},
              {"answer_delay_ms", a.answer_delay_ms}, {"timed_seconds", timed_s}, {"decisions_per_s", per_s},
              {"pass_turns", {{"mean", pass_mean}, {"max", pass_max}}},
              {"round_trip_p99_ms_per_user", {{"median", percentile(user_p99, 0.5)}, {"worst", user_p99.empty() ? 0.0 : *std::max_element(user_p99.begin(), user_p99.end())}}}, {"max_users", a.max_users}, {"turns", a.turns}, {"rate", a.rate}, {"decided", decided.size()}, {"errors", errors}, {"error_codes", json::object()}, {"approval", decided.empty() ? 0.0 : double(approved) / double(decided.size())},
              {"updates", update_spans.size()}, {"largest_update_batch", largest_batch}, {"applied_turns_during_run", applied},
              {"logged_turns", logged}, {"exit_status", status},
              {"seconds", now_ms() / 1000},
              {"rss_mb", json::array()},
              {"decision_ms", {{"with_update_running", {{"count", during.size()}, {"p50", percentile(during, 0.5)}, {"p99", percentile(during, 0.99)}}},
                               {"without_update", {{"count", outside.size()}, {"p50", percentile(outside, 0.5)}, {"p99", percentile(outside, 0.99)}}}}},
              {"round_trip_ms", {{"with_update_running", {{"p50", percentile(rt_during, 0.5)}, {"p99", percentile(rt_during, 0.99)}}},
                                 {"without_update", {{"p50", percentile(rt_outside, 0.5)}, {"p99", percentile(rt_outside, 0.99)}}}}},
              {"summary", summary}};
  for (const auto& [code, e] : error_codes) out["error_codes"][code] = {{"count", e.first}, {"first_message", e.second}};
  for (const auto& [n, kb] : rss) out["rss_mb"].push_back({{"turns", n}, {"mb", static_cast<double>(kb) / 1024}});
  char pace_text[64];
  std::snprintf(pace_text, sizeof pace_text, "%g turns/s", a.rate);
  const std::string pace = a.rate > 0 ? pace_text : "back to back";
  std::printf("grpo load (%s, %d user(s)%s, %s): %d turns in %.1f s, %zu updates, %lld errors, every turn logged: %s (%lld)\n",
              a.serve ? "grpo serve" : "grpo online", users, a.concurrent ? ", a client each" : "",
              pace.c_str(), a.turns, now_ms() / 1000,
              update_spans.size(), static_cast<long long>(errors), logged == a.turns ? "yes" : "NO", static_cast<long long>(logged));
  for (const auto& [code, e] : error_codes)
    std::printf("errors %s: %lld (the first: %s)\n", code.c_str(), static_cast<long long>(e.first), e.second.c_str());
  std::printf("learner: %lld of %zu answered turns applied while the turns ran (largest update: %lld turns)\n",
              static_cast<long long>(applied), decided.size(), static_cast<long long>(largest_batch));
  std::printf("resident size: %.1f MB at the start, %.1f MB at the end", static_cast<double>(rss.front().second) / 1024,
              static_cast<double>(rss.back().second) / 1024);
  long peak = 0;
  for (const auto& r : rss) peak = std::max(peak, r.second);
  std::printf(" (largest sample %.1f MB)\n", static_cast<double>(peak) / 1024);
  std::printf("decision latency inside the loop: p50 %.2f / p99 %.2f ms while an update ran (%zu decisions), "
              "p50 %.2f / p99 %.2f ms otherwise (%zu)\n",
              percentile(during, 0.5), percentile(during, 0.99), during.size(), percentile(outside, 0.5),
              percentile(outside, 0.99), outside.size());
  std::printf("round trip (request to decision line): p99 %.2f ms while an update ran, %.2f ms otherwise\n",
              percentile(rt_during, 0.99), percentile(rt_outside, 0.99));
  std::printf("throughput: %.1f decisions/s over %.1f s%s; turns per pass: mean %.2f, largest %lld; "
              "round trip p99 per user: median %.1f ms, worst %.1f ms\n",
              per_s, timed_s, a.concurrent ? " (every user loaded first)" : "", pass_mean, static_cast<long long>(pass_max),
              percentile(user_p99, 0.5), user_p99.empty() ? 0.0 : *std::max_element(user_p99.begin(), user_p99.end()));
  if (!a.json_out.empty()) {
    if (fs::path(a.json_out).has_parent_path()) fs::create_directories(fs::path(a.json_out).parent_path());
    std::ofstream(a.json_out) << out.dump(2) << "\n";
  }
  if (status != 0) throw std::runtime_error("grpo online exited with status " + std::to_string(status));
  if (logged != a.turns) throw std::runtime_error("only " + std::to_string(logged) + " of " + std::to_string(a.turns) + " turns are in the log");
}

}  // namespace

void add_load_command(CLI::App& app) {
  auto a = std::make_shared<LoadArgs>();
  auto* cmd = app.add_subcommand("load", "Load test: N turns with answers through grpo online; memory, latency with and without updates, the log");
  cmd->add_option("--policy", a->policy, "SFT policy directory")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--init-adapters", a->init_adapters, "Adapters to start from")->check(CLI::ExistingDirectory);
  cmd->add_option("--state", a->state, "State directory (with --serve: a fresh state root, every user counted from zero)")->required();
  cmd->add_option("--data", a->data, "Dialogue records (JSONL or CSV) to cycle through")->required()->check(CLI::ExistingFile);
  cmd->add_option("--turns", a->turns, "Turns, each answered")->check(CLI::Range(1, 100000000))->capture_default_str();
  cmd->add_option("--batch", a->batch, "Answered turns per update")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--rate", a->rate, "Turns per second, all users together (0 = back to back: each as soon as the last is answered)")
      ->check(CLI::Validator(
          [](const std::string& s) {
            const double r = std::strtod(s.c_str(), nullptr);  // CLI11 has parsed it as a number already
            return r == 0 || r >= 1e-3 ? std::string() : std::string("must be 0 or at least 0.001 turns per second");
          },
          "RATE"))
      ->capture_default_str();
  cmd->add_option("--max-update-batch", a->max_update_batch, "Most answered turns in one update when the learner fell behind (0 = 4 x --batch)")
      ->check(CLI::Range(0, 1000000))->capture_default_str();
  cmd->add_option("--threads", a->threads, "libtorch threads of grpo online (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer());
  cmd->add_option("--json", a->json_out, "Write the figures as JSON");
  cmd->add_flag("--serve", a->serve, "Load grpo serve (loopback ZeroMQ) instead of grpo online; --state is its state root");
  cmd->add_option("--users", a->users, "With --serve: users taking turns")->check(CLI::Range(1, 1000))->capture_default_str();
  cmd->add_flag("--concurrent", a->concurrent,
                "With --serve: every user a client of their own (a socket and a thread) sending at their own pace (--rate / --users each)");
  cmd->add_option("--max-batch", a->max_batch, "With --serve: grpo serve's --max-batch, turns decided in one pass (1 = no batching; 0 = its default)")
      ->check(CLI::Range(0, 4096))->capture_default_str();
  cmd->add_option("--answer-delay", a->answer_delay_ms, "With --concurrent: milliseconds a user takes to answer a decision")
      ->check(CLI::Range(0.0, 600000.0))->capture_default_str();
  cmd->add_option("--max-users", a->max_users, "With --serve: users grpo serve holds in memory (--max-users; 0 = its default)")
      ->check(CLI::Range(0, 100000))->capture_default_str();
  cmd->callback([a] { run_load(*a); });
}

}  // namespace grpo::apps
