// grpo load: a load test of the online loop. Drives `grpo online --mode jsonl` (a child process,
// exactly as a robot stack would), or with --serve `grpo serve` over loopback ZeroMQ with --users
// users taking turns, with N turns and their answers, and reports whether memory stays flat
// (resident size at the start, every 1000 turns, at the end), whether decisions wait for updates
// (decision latency, median and p99, for decisions made while an update ran and for the others),
// and whether every turn reached the log. docs/reliability.md.

#include "commands.hpp"

#include <grpo/data/dialogue.hpp>
#include <grpo/data/labels.hpp>
#include <grpo/data/percentiles.hpp>
#include <grpo/online/protocol_child.hpp>

#include <zmq.hpp>

#include <algorithm>
#include <csignal>
#include <cstdlib>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <iostream>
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

void run_load(const LoadArgs& a) {
  const auto labels_path = fs::path(a.policy) / "labels.json";
  const auto labels = fs::exists(labels_path) ? data::LabelSet::load(labels_path.string()) : data::LabelSet::paper_default();
  const auto records = data::read_dialogues(a.data, labels);
  if (records.empty()) throw std::runtime_error(a.data + ": no dialogue records");

  if (!a.serve && a.max_users > 0) throw std::invalid_argument("--max-users needs --serve");
  std::vector<std::string> argv;
  if (a.serve) {
    argv = {online::current_executable_path(), "serve", "--policy", a.policy, "--state-root", a.state, "--router", "tcp://127.0.0.1:*",
            "--pub", "tcp://127.0.0.1:*"};
    if (a.max_users > 0) argv.insert(argv.end(), {"--max-users", std::to_string(a.max_users)});
  } else {
    argv = {online::current_executable_path(), "online", "--policy", a.policy, "--state", a.state, "--mode", "jsonl"};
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

  struct Decided {
    double at_ms, latency_ms, round_trip_ms;
  };
  std::vector<Decided> decided;
  std::vector<std::pair<double, double>> update_spans;  // [start, end] in ms since t0
  std::int64_t largest_batch = 0, applied = 0;          // over the updates (all users)
  std::vector<std::pair<int, long>> rss;                // (turns done, KB)
  rss.emplace_back(0, resident_kb(online->pid()));
  std::int64_t errors = 0, approved = 0;
  std::map<std::string, std::pair<std::int64_t, std::string>> error_codes;  // code -> (count, first message)
  // Reads lines until the reply of the request just sent; update events on the way are kept.
  auto reply = [&]() {
    for (;;) {
      auto j = online->receive();
      const auto type = j.value("type", "");
      if (type == "update") {
        const double end = now_ms();
        update_spans.emplace_back(end - j.value("ms", 0.0), end);
        if (!j.value("discarded", false)) {  // a discarded update applied nothing
          largest_batch = std::max(largest_batch, j.value("batch", std::int64_t{0}));
          applied += j.value("batch", std::int64_t{0});
        }
        continue;
      }
      if (type == "error") {
        ++errors;
        auto& e = error_codes[j.value("code", "?")];
        if (e.first++ == 0) e.second = j.value("message", "");
      }
      return j;
    }
  };
  const auto labels_names = [&] {
    std::vector<std::string> v;
    for (std::size_t k = 0; k < labels.size(); ++k) v.push_back(labels.display(k));
    return v;
  }();
  const auto paced_start = Clock::now();
  for (int i = 0; i < a.turns; ++i) {
    if (a.rate > 0)
      std::this_thread::sleep_until(paced_start + std::chrono::duration_cast<Clock::duration>(
                                                      std::chrono::duration<double>(static_cast<double>(i) / a.rate)));
    const auto& r = records[static_cast<std::size_t>(i) % records.size()];
    const auto id = "L" + std::to_string(i);
    const double sent = now_ms();
    json turn = {{"type", "turn"}, {"id", id}, {"human", r.human}, {"robot", r.robot}};
    json answer = {{"type", "feedback"}, {"id", id}};
    if (a.serve) turn["user"] = answer["user"] = user_of(i);
    online->send(turn);
    const auto d = reply();
    if (d.value("type", "") != "decision") continue;
    decided.push_back({now_ms(), d["latency_ms"].get<double>(), now_ms() - sent});
    const bool yes = d["emotion"].get<std::string>() == labels_names[static_cast<std::size_t>(r.emotion)];
    approved += yes ? 1 : 0;
    answer["approved"] = yes;
    online->send(answer);
    reply();
    if ((i + 1) % 1000 == 0) rss.emplace_back(i + 1, resident_kb(online->pid()));
  }
  rss.emplace_back(a.turns, resident_kb(online->pid()));
  json summary;
  const int status = online->finish(summary);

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
  json out = {{"process", a.serve ? "grpo serve" : "grpo online"}, {"users", users}, {"max_users", a.max_users}, {"turns", a.turns}, {"rate", a.rate}, {"decided", decided.size()}, {"errors", errors}, {"error_codes", json::object()}, {"approval", decided.empty() ? 0.0 : double(approved) / double(decided.size())},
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
  std::printf("grpo load (%s, %d user(s), %s): %d turns in %.1f s, %zu updates, %lld errors, every turn logged: %s (%lld)\n",
              a.serve ? "grpo serve" : "grpo online", users,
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
  cmd->add_option("--max-users", a->max_users, "With --serve: users grpo serve holds in memory (--max-users; 0 = its default)")
      ->check(CLI::Range(0, 100000))->capture_default_str();
  cmd->callback([a] { run_load(*a); });
}

}  // namespace grpo::apps
