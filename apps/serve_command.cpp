// grpo serve: the emotion manager as a ZeroMQ service for several robots and users (docs/protocol.md,
// "grpo serve"). A ROUTER socket takes the protocol's requests, each with a required "user", and
// answers each with one reply; a PUB socket sends every user's update events. Each user has an
// emotion manager of their own (adapters, state directory, log) on one shared copy of the base
// policy's frozen weights (grpo/online/shared_base.hpp, loaded before the sockets bind); their
// updates run one at a time on one shared update thread; a user's first request loads their state on a loader thread, so
// that nobody else's decisions wait; the turns pending for all users are decided together, in one
// pass through the shared frozen layers (online::decide_across). At
// --max-users, a new user's first request releases the least recently used idle user (saved and
// closed on the saver thread; their state reloads when they come back); when none is idle, the new
// user's requests wait (--admission-wait) until one is, while everybody else is served.

#include "commands.hpp"
#include "curve_keys.hpp"
#include "stop_signals.hpp"
#include "user_name.hpp"

#include <grpo/online/emotion_manager.hpp>
#include <grpo/online/protocol.hpp>
#include <grpo/online/session.hpp>
#include <grpo/online/shared_base.hpp>
#include <grpo/online/update_thread.hpp>

#include <zmq.hpp>

#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <variant>

namespace fs = std::filesystem;

namespace grpo::apps {
namespace {

using nlohmann::json;

// libtorch's messages carry a stack trace after the first line.
std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

std::atomic<bool> g_stop{false};
extern "C" void on_stop_signal(int) { g_stop = true; }

struct ServeArgs {
  online::OnlineOptions o;
  std::string state_root;
  std::string router = "tcp://127.0.0.1:5570", pub = "tcp://127.0.0.1:5571";
  int max_users = 16;
  double admission_wait = 30;  // seconds a new user's requests wait for room when every held user is busy
  int max_batch = 32;
  int max_queue = 1024;  // requests waiting for one user
  std::string curve_secret;  // the server's secret certificate: CURVE on both sockets
  std::string clients_dir;   // NAME.key: the public certificate of user NAME
};

// The largest request the ROUTER takes (ZeroMQ drops a longer message and the peer's connection).
constexpr std::int64_t kMaxRequestBytes = 1 << 20;

// --clients DIR: every NAME.key in it is the public certificate of user NAME (curve_keys.hpp).
std::map<std::string, std::string> read_client_keys(const std::string& dir) {
  auto users = read_curve_clients(dir);  // public key -> user
  for (const auto& [key, user] : users)
    if (!is_user_name(user))
      throw std::runtime_error((fs::path(dir) / (user + ".key")).string() + ": '" + user + "' is not a user name grpo serve accepts");
  return users;
}

bool is_loopback(const std::string& endpoint) {
  return endpoint.rfind("tcp://127.", 0) == 0 || endpoint.rfind("tcp://localhost:", 0) == 0 ||
         endpoint.rfind("tcp://[::1]:", 0) == 0 || endpoint.rfind("ipc://", 0) == 0 || endpoint.rfind("inproc://", 0) == 0;
}

// One request waiting to be served: the ROUTER envelope to answer to, and the request.
struct Pending {
  std::vector<zmq::message_t> envelope;  // the peer's identity frame(s) and a REQ client's empty delimiter
  online::Request request;
  std::string user;
};

struct User {
  std::unique_ptr<online::EmotionManager> manager;
  bool admitted = true;        // false: waiting for room (--max-users held, none idle), not held
  std::chrono::steady_clock::time_point waiting_since;
  bool loading = true;
  bool releasing = false;      // being saved and closed on the saver thread (manager moved there)
  int saves_in_flight = 0;     // save requests on the saver thread (they hold the manager)
  std::uint64_t last_used = 0; // request counter at this user's latest request
  std::deque<Pending> queue;
};

class Server {
 public:
  explicit Server(ServeArgs a)
      : args_(std::move(a)), router_(ctx_, zmq::socket_type::router), pub_(ctx_, zmq::socket_type::pub),
        learner_(std::make_shared<online::UpdateThread>()), base_(online::SharedBase::load(args_.o)) {
    router_.set(zmq::sockopt::maxmsgsize, kMaxRequestBytes);
    router_.set(zmq::sockopt::linger, 0);  // a peer that stopped reading never holds up the exit
    pub_.set(zmq::sockopt::linger, 0);
    if (!args_.curve_secret.empty()) {
      // CURVE on both sockets; the ZAP handler (this thread, beside the requests) admits the keys
      // of --clients and names each connection's user. Bound before the sockets, so that no
      // handshake ever finds it missing (libzmq would then admit everyone).
      const auto server = io::read_curve_certificate(args_.curve_secret);
      if (server.secret_key.empty())
        throw std::runtime_error("--curve-secret " + args_.curve_secret + ": a public certificate (give the .key_secret file)");
      client_users_ = read_client_keys(args_.clients_dir);
      zap_ = zmq::socket_t(ctx_, zmq::socket_type::rep);
      zap_.set(zmq::sockopt::linger, 0);
      zap_.bind("inproc://zeromq.zap.01");
      make_curve_server(router_, server);
      make_curve_server(pub_, server);
      watches_.push_back({"request", HandshakeWatch(ctx_, router_, false)});
      watches_.push_back({"events", HandshakeWatch(ctx_, pub_, false)});
      std::cerr << "grpo serve: CURVE on, " << client_users_.size() << " client key(s) from " << args_.clients_dir << "\n";
    } else {
      for (const auto* endpoint : {&args_.router, &args_.pub})
        if (!is_loopback(*endpoint))
          std::cerr << "grpo serve: warning: " << *endpoint << " is reachable from other hosts and not authenticated; "
                    << "anyone who reaches it can act as any user or read every update (--curve-secret, --clients)\n";
    }
    router_.bind(args_.router);
    pub_.bind(args_.pub);
    loader_ = std::thread([this] { load_loop(); });
    saver_ = std::thread([this] { save_loop(); });
  }
  ~Server() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      loader_stop_ = saver_stop_ = true;
    }
    loader_cv_.notify_all();
    saver_cv_.notify_all();
    if (loader_.joinable()) loader_.join();
    if (saver_.joinable()) saver_.join();
    // The managers finish (their updates' callbacks still reach events_ and mutex_, declared before)
    // before anything else goes.
    users_.clear();
  }

  std::string router_endpoint() { return router_.get(zmq::sockopt::last_endpoint); }
  std::string pub_endpoint() { return pub_.get(zmq::sockopt::last_endpoint); }

  void run() {
    while (!g_stop) {
      std::vector<zmq::pollitem_t> items{{router_.handle(), 0, ZMQ_POLLIN, 0}};
      if (zap_) items.push_back({zap_.handle(), 0, ZMQ_POLLIN, 0});
      for (auto& w : watches_) items.push_back({w.watch.events().handle(), 0, ZMQ_POLLIN, 0});
      try {
        zmq::poll(items.data(), items.size(), std::chrono::milliseconds(10));
      } catch (const zmq::error_t& e) {
        if (e.num() == EINTR) continue;  // SIGINT / SIGTERM: the loop condition sees it
        throw;
      }
      if (zap_ && (items[1].revents & ZMQ_POLLIN)) answer_zap();
      say_failed_handshakes();
      publish_events();
      take_loaded();
      send_saved();
      if (items[0].revents & ZMQ_POLLIN) receive_all();
      admit_waiting();
      serve_queues();
    }
  }

  std::int64_t refused_connections() const { return refused_; }
  std::int64_t failed_handshakes() const { return failed_handshakes_; }
  std::int64_t forbidden_requests() const { return forbidden_; }

  // Finishes every user: running updates, last checkpoints, the logs' end records.
  int finish() {
    stopping_ = true;
    for (const auto& name : waiting_) {
      const auto it = users_.find(name);
      if (it == users_.end()) continue;
      for (auto& p : it->second.queue) reply_error(p.envelope, p.request.id, name, "internal", "grpo serve is stopping");
      users_.erase(it);
    }
    waiting_.clear();
    {
      std::unique_lock<std::mutex> lock(mutex_);
      loader_cv_.wait(lock, [&] { return to_load_.empty() && !loader_busy_; });
      saver_cv_.wait(lock, [&] { return to_save_.empty() && !saver_busy_; });
    }
    take_loaded();
    send_saved();
    int status = 0;
    for (auto& [name, u] : users_) {
      if (!u.manager) continue;
      const auto s = u.manager->finish();
      if (!s.checkpoint_error.empty()) {
        std::cerr << "grpo serve: user " << name << ": the final checkpoint failed: " << s.checkpoint_error << "\n";
        status = 1;
      }
    }
    publish_events();
    return status;
  }

 private:
  // ---- update events: from the update thread, published by the main thread (sockets are not shared)
  void publish_events() {
    std::deque<std::pair<std::string, json>> events;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      events.swap(events_);
    }
    for (auto& [user, j] : events) {
      const std::string topic = "update/" + user + "/";  // ended, so that update/ann/ is not a prefix of update/anna/
      const auto text = j.dump(-1, ' ', false, json::error_handler_t::replace);
      pub_.send(zmq::buffer(topic), zmq::send_flags::sndmore);
      pub_.send(zmq::buffer(text), zmq::send_flags::none);
    }
  }

  // ---- loading users off the main thread
  void load_loop() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      loader_cv_.wait(lock, [&] { return loader_stop_ || !to_load_.empty(); });
      if (to_load_.empty()) return;
      const auto name = to_load_.front();
      to_load_.pop_front();
      loader_busy_ = true;
      lock.unlock();
      Loaded result{name, nullptr, ""};
      try {
        auto o = args_.o;
        o.state_dir = (fs::path(args_.state_root) / "users" / name).string();
        o.seed = online::user_seed(args_.o.seed, name);  // a new state's draws: the user's own
        o.update_thread = learner_;
        o.shared_base = base_;
        result.manager = std::make_unique<online::EmotionManager>(o);
        result.manager->on_update([this, name](const online::UpdateReport& r) {
          auto j = online::update_event(r);
          j["user"] = name;
          std::lock_guard<std::mutex> l(mutex_);
          events_.emplace_back(name, std::move(j));
        });
      } catch (const std::exception& e) {
        result.error = first_line(e.what());
      }
      lock.lock();
      loaded_.push_back(std::move(result));
      loader_busy_ = false;
      loader_cv_.notify_all();
    }
  }

  void take_loaded() {
    std::deque<Loaded> done;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done.swap(loaded_);
    }
    for (auto& l : done) {
      auto& u = users_[l.name];
      u.loading = false;
      u.manager = std::move(l.manager);
      if (u.manager) {
        std::cerr << "grpo serve: user " << l.name << " ready (session " << u.manager->open_report().session << ", "
                  << u.manager->stats().updates << " updates)\n";
        continue;
      }
      // A state that cannot be opened: every waiting request gets why, and the user is not held
      // (a later request tries again; it does not count against --max-users).
      std::cerr << "grpo serve: user " << l.name << ": " << l.error << "\n";
      for (auto& p : u.queue) reply_error(p.envelope, p.request.id, l.name, "internal", "user state: " + l.error);
      users_.erase(l.name);
    }
  }

  // ---- saves off the main thread (save() may wait for an update: a manager allows it beside decisions)
  struct Save {
    std::vector<zmq::message_t> envelope;
    std::string id, user;
    online::EmotionManager* manager = nullptr;
    json reply;
    std::unique_ptr<online::EmotionManager> released;  // a release: finished, then destroyed here
    std::string release_error;
  };

  void save_loop() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      saver_cv_.wait(lock, [&] { return saver_stop_ || !to_save_.empty(); });
      if (to_save_.empty()) return;
      auto job = std::move(to_save_.front());
      to_save_.pop_front();
      saver_busy_ = true;
      lock.unlock();
      if (job.released) {
        try {
          job.release_error = job.released->finish().checkpoint_error;
        } catch (const std::exception& e) {
          job.release_error = e.what();
        }
        job.released.reset();  // the user's memory goes now, off the main thread
        // glibc keeps the freed pages of a released user inside its heaps; without handing them
        // back, the resident size ratchets up with every user that comes and goes. Every 4th
        // release: trimming after each one slowed the main thread's round trips (docs/performance.md).
        if (++releases_done_ % 4 == 0) ::malloc_trim(0);
        lock.lock();
        saved_.push_back(std::move(job));
        saver_busy_ = false;
        saver_cv_.notify_all();
        continue;
      }
      try {
        job.manager->save();
        job.reply = online::save_reply(*job.manager);
      } catch (const std::exception& e) {
        job.reply = online::error_reply_for(e, "", 0);
      }
      if (!job.id.empty()) job.reply["id"] = job.id;
      job.reply["user"] = job.user;
      lock.lock();
      saved_.push_back(std::move(job));
      saver_busy_ = false;
      saver_cv_.notify_all();
    }
  }

  void send_saved() {
    std::deque<Save> done;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done.swap(saved_);
    }
    for (auto& s : done) {
      auto it = users_.find(s.user);
      if (s.manager == nullptr) {  // a release
        if (it != users_.end()) released(it, s.release_error);
        continue;
      }
      if (it != users_.end()) --it->second.saves_in_flight;
      reply(s.envelope, s.reply);
    }
  }

  // ---- --max-users: the least recently used idle user makes room
  // Idle: loaded, nothing queued or saving, no turn waiting for its answer, no update running.
  bool release_idle_user() {
    auto best = users_.end();
    for (auto it = users_.begin(); it != users_.end(); ++it) {
      const auto& u = it->second;
      if (u.loading || u.releasing || !u.manager || !u.queue.empty() || u.saves_in_flight > 0) continue;
      const auto s = u.manager->stats();
      if (s.pending > 0 || s.update_running) continue;
      if (best == users_.end() || u.last_used < best->second.last_used) best = it;
    }
    if (best == users_.end()) return false;
    best->second.releasing = true;
    std::cerr << "grpo serve: releasing user " << best->first << " (least recently used idle user, --max-users "
              << args_.max_users << ")\n";
    {
      std::lock_guard<std::mutex> lock(mutex_);
      Save job;
      job.user = best->first;
      job.released = std::move(best->second.manager);
      to_save_.push_back(std::move(job));
    }
    saver_cv_.notify_all();
    return true;
  }

  void released(std::map<std::string, User>::iterator it, const std::string& error) {
    auto& u = it->second;
    u.releasing = false;
    if (!error.empty())
      std::cerr << "grpo serve: user " << it->first << ": the checkpoint at release failed: " << first_line(error) << "\n";
    if (!u.queue.empty() && stopping_) {
      for (auto& p : u.queue) reply_error(p.envelope, p.request.id, it->first, "internal", "grpo serve is stopping");
      u.queue.clear();
    }
    if (u.queue.empty()) {
      users_.erase(it);
      return;
    }
    // They came back while being released: load them again, within --max-users (they count now),
    // or wait for room like a new user.
    if (held_users() > args_.max_users && !release_idle_user()) {
      if (args_.admission_wait <= 0) {
        refuse_all(it, 0);
        return;
      }
      wait_for_room(it);
      return;
    }
    start_loading(it);
  }

  // Users in memory or being loaded: those --max-users bounds (not the ones being released, not
  // the ones waiting for room).
  int held_users() const {
    int n = 0;
    for (const auto& [name, u] : users_) n += u.releasing || !u.admitted ? 0 : 1;
    return n;
  }
  bool room_for_one() { return held_users() < args_.max_users || release_idle_user(); }

  void start_loading(std::map<std::string, User>::iterator it) {
    it->second.admitted = true;
    it->second.loading = true;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      to_load_.push_back(it->first);
    }
    loader_cv_.notify_all();
  }

  // ---- --admission-wait: a user who finds no room waits, in arrival order, for a held user to
  // become idle (an answered turn, an update done); only their own requests wait.
  void wait_for_room(std::map<std::string, User>::iterator it) {
    it->second.admitted = false;
    it->second.loading = false;
    it->second.waiting_since = std::chrono::steady_clock::now();
    waiting_.push_back(it->first);
  }

  // too_many_users' message; waited_s > 0: how long the user waited for room.
  std::string no_room_message(double waited_s) const {
    char waited[64] = "";
    if (waited_s > 0) std::snprintf(waited, sizeof(waited), " for %.1f s (--admission-wait)", waited_s);
    return "this server holds " + std::to_string(args_.max_users) + " users (--max-users) and none was idle" + waited +
           " (each has requests, turns waiting for answers, or an update)";
  }

  void refuse_all(std::map<std::string, User>::iterator it, double waited_s) {
    for (auto& p : it->second.queue)
      reply_error(p.envelope, p.request.id, it->first, "too_many_users", no_room_message(waited_s));
    users_.erase(it);
  }

  void admit_waiting() {
    while (!waiting_.empty()) {
      const auto it = users_.find(waiting_.front());
      if (it == users_.end() || it->second.admitted) {
        waiting_.pop_front();
        continue;
      }
      if (!room_for_one()) break;
      waiting_.pop_front();
      start_loading(it);
    }
    const auto now = std::chrono::steady_clock::now();
    for (auto w = waiting_.begin(); w != waiting_.end();) {
      const auto it = users_.find(*w);
      if (it == users_.end()) {
        w = waiting_.erase(w);
        continue;
      }
      const double waited = std::chrono::duration<double>(now - it->second.waiting_since).count();
      if (waited < args_.admission_wait) {
        ++w;
        continue;
      }
      refuse_all(it, waited);
      w = waiting_.erase(w);
    }
  }

  // ---- ZAP (RFC 27): a CURVE handshake asks whether a client key may connect, and as whom
  // Each refused (address, reason) is logged once, then only counted: a peer that retries every
  // 100 ms (libzmq's reconnect interval), or many of them, cannot flood stderr.
  void answer_zap() {
    while (const auto d = answer_zap_request(zap_, client_users_)) {
      if (d->admitted) continue;
      ++refused_;
      if (said_.first("refused " + d->address + " " + d->why))
        std::cerr << "grpo serve: refused a connection from " << d->address << ": " << d->why
                  << " (further refusals of it are counted, not logged; " << refused_ << " so far)\n";
    }
  }
  // A handshake that failed before any ZAP request (a client without CURVE, or one holding another
  // server key) is said once per socket and reason, then only counted.
  void say_failed_handshakes() {
    for (auto& w : watches_)
      while (const auto f = w.watch.next()) {
        ++failed_handshakes_;
        const auto& [endpoint, failure] = *f;
        if (said_.first("handshake " + w.socket + " " + failure.why))
          std::cerr << "grpo serve: a CURVE handshake on the " << w.socket << " socket (" << endpoint << ") failed: " << failure.why
                    << " (further ones are counted, not logged)\n";
      }
  }

  // ---- requests
  void reply(std::vector<zmq::message_t>& envelope, const json& j) {
    for (auto& frame : envelope) router_.send(frame, zmq::send_flags::sndmore);
    const auto text = j.dump(-1, ' ', false, json::error_handler_t::replace);
    router_.send(zmq::buffer(text), zmq::send_flags::none);
  }

  void reply_error(std::vector<zmq::message_t>& envelope, const std::string& id, const std::optional<std::string>& user,
                   const std::string& code, const std::string& message) {
    json j = {{"type", "error"}, {"code", code}, {"message", message}};
    if (!id.empty()) j["id"] = id;
    if (user) j["user"] = *user;
    reply(envelope, j);
  }

  void receive_all() {
    for (int n = 0; n < 1024; ++n) {
      auto frames = receive_waiting_message(router_);
      if (frames.empty()) return;
      if (frames.size() < 2) continue;  // no envelope: nobody to answer
      Pending p;
      const std::string body = frames.back().to_string();
      // With CURVE, the user the connection's key belongs to (ZAP named it): the only one it may act for.
      std::string authenticated;
      if (zap_) {
        const char* uid = zmq_msg_gets(frames.back().handle(), "User-Id");
        if (uid != nullptr) authenticated = uid;
      }
      frames.pop_back();
      p.envelope = std::move(frames);
      auto read = read_serve_request(body);
      if (read.refusal) {
        reply(p.envelope, *read.refusal);
        continue;
      }
      p.request = std::move(read.request);
      p.user = std::move(read.user);
      const auto& id = p.request.id;
      if (zap_ && (authenticated.empty() || p.user != authenticated)) {  // no User-Id: never admitted
        ++forbidden_;
        std::cerr << "grpo serve: refused a request of " << authenticated << " for user " << p.user << "\n";
        reply_error(p.envelope, id, p.user, "forbidden",
                    authenticated.empty() ? "this connection has no authenticated user"
                                          : "this connection's key is user " + authenticated + "'s; it cannot act for " + p.user);
        continue;
      }
      auto it = users_.find(p.user);
      if (it == users_.end()) {
        // Behind anyone already waiting for room: admitted in arrival order.
        const bool room = waiting_.empty() && room_for_one();
        if (!room && args_.admission_wait <= 0) {
          reply_error(p.envelope, id, p.user, "too_many_users", no_room_message(0));
          continue;
        }
        it = users_.emplace(p.user, User{}).first;
        if (room) start_loading(it);
        else wait_for_room(it);
      }
      if (static_cast<int>(it->second.queue.size()) >= args_.max_queue) {
        reply_error(p.envelope, id, p.user, "overloaded",
                    std::to_string(args_.max_queue) + " requests already wait for this user (--max-queue)");
        continue;
      }
      it->second.last_used = ++requests_;
      it->second.queue.push_back(std::move(p));
    }
  }

  // Every held user's queue, in order: answers, saves and stats as they come; the turns at the
  // heads of the queues decided together, in one pass through the shared frozen layers
  // (online::decide_across), until every queue is empty.
  void serve_queues() {
    for (;;) {
      std::vector<std::string> deciding;  // users whose next request is a turn
      for (auto& [name, u] : users_) {
        if (u.loading || !u.manager) continue;
        while (!u.queue.empty() && u.queue.front().request.type != online::RequestType::kTurn) {
          if (u.queue.front().request.type == online::RequestType::kFeedback) {
            answer_all(name, u);
          } else {
            serve_one(name, *u.manager, u.queue.front());
            u.queue.pop_front();
          }
        }
        if (!u.queue.empty()) deciding.push_back(name);
      }
      if (deciding.empty()) return;
      decide_turns(deciding);
    }
  }

  // One pass: up to --max-batch turns from the heads of these users' queues, taken one per user in
  // turn (the first user taken rotates from pass to pass, so that nobody's turns always wait for
  // the next one). A user whose turns are refused together (one of them is) gets them decided one by
  // one, so that each gets its own reply.
  void decide_turns(const std::vector<std::string>& deciding) {
    std::map<std::string, std::vector<Pending>> taken;
    std::size_t count = 0;
    const auto n = deciding.size();
    const auto start = static_cast<std::size_t>(passes_++ % n);
    for (bool more = true; more && static_cast<int>(count) < args_.max_batch;) {
      more = false;
      for (std::size_t k = 0; k < n && static_cast<int>(count) < args_.max_batch; ++k) {
        const auto& name = deciding[(start + k) % n];
        auto& q = users_.at(name).queue;
        if (q.empty() || q.front().request.type != online::RequestType::kTurn) continue;
        taken[name].push_back(std::move(q.front()));
        q.pop_front();
        ++count;
        more = true;
      }
    }
    std::vector<online::ManagerTurns> work;
    for (const auto& [name, turns] : taken) {
      online::ManagerTurns m{users_.at(name).manager.get(), {}};
      for (const auto& p : turns)
        m.turns.push_back({p.request.human, p.request.has_robot ? std::optional<std::string>(p.request.robot) : std::nullopt,
                           p.request.id});
      work.push_back(std::move(m));
    }
    const auto outcomes = online::decide_across(work);
    std::size_t i = 0;
    for (auto& [name, turns] : taken) {
      const auto& outcome = outcomes[i++];
      if (!outcome.error) {
        for (std::size_t t = 0; t < turns.size(); ++t) {
          auto j = online::decision_reply(outcome.decisions[t]);
          j["user"] = name;
          reply(turns[t].envelope, j);
        }
        continue;
      }
      try {
        std::rethrow_exception(outcome.error);
      } catch (const online::OnlineError& e) {  // nothing of theirs was decided
        if (turns.size() == 1) reply_error(turns[0].envelope, turns[0].request.id, name, e.code(), e.what());
        else
          for (auto& p : turns) serve_one(name, *users_.at(name).manager, p);
      } catch (const std::exception& e) {
        for (auto& p : turns) reply_error(p.envelope, p.request.id, name, "internal", first_line(e.what()));
      } catch (...) {
        for (auto& p : turns) reply_error(p.envelope, p.request.id, name, "internal", "an unknown error");
      }
    }
  }

  // The answers at the head of a user's queue, taken together: one log sync makes them durable.
  void answer_all(const std::string& name, User& u) {
    std::vector<Pending> answers;
    while (!u.queue.empty() && u.queue.front().request.type == online::RequestType::kFeedback) {
      answers.push_back(std::move(u.queue.front()));
      u.queue.pop_front();
    }
    std::vector<online::NumberedRequest> requests;
    for (const auto& p : answers) requests.push_back({p.request, 0});
    const auto replies = online::ProtocolSession(*u.manager).answer(requests);
    for (std::size_t i = 0; i < answers.size(); ++i) {
      auto j = replies[i];
      j["user"] = name;
      if (answers.size() > 1 && j.at("type") == "ack") j["batch"] = answers.size();
      reply(answers[i].envelope, j);
    }
  }

  void serve_one(const std::string& name, online::EmotionManager& m, Pending& p) {
    if (p.request.type == online::RequestType::kSave) {
      // save() waits for the user's update, which may queue behind other users' on the one update
      // thread: it runs on the saver thread, and its ack comes when it is done.
      std::lock_guard<std::mutex> lock(mutex_);
      Save job;
      job.envelope = std::move(p.envelope);
      job.id = p.request.id;
      job.user = name;
      job.manager = &m;
      to_save_.push_back(std::move(job));
      ++users_.at(name).saves_in_flight;
      saver_cv_.notify_all();
      return;
    }
    auto j = online::ProtocolSession(m).serve({p.request, 0});
    j["user"] = name;
    reply(p.envelope, j);
  }


  struct Loaded {
    std::string name;
    std::unique_ptr<online::EmotionManager> manager;
    std::string error;
  };

  ServeArgs args_;
  zmq::context_t ctx_;
  zmq::socket_t router_, pub_;
  zmq::socket_t zap_;                                // CURVE only
  std::map<std::string, std::string> client_users_;  // public key -> user
  std::int64_t refused_ = 0, forbidden_ = 0;
  SaidOnce said_;                                    // refusals and failed handshakes already logged
  struct Watched {
    std::string socket;  // which: "request" or "events"
    HandshakeWatch watch;
  };
  std::vector<Watched> watches_;                     // CURVE only: each socket's failed handshakes
  std::int64_t failed_handshakes_ = 0;
  std::shared_ptr<online::UpdateThread> learner_;
  std::shared_ptr<const online::SharedBase> base_;  // every user's frozen weights, one copy
  std::uint64_t releases_done_ = 0;                  // saver thread only

  std::mutex mutex_;  // guards what follows, up to the threads
  std::condition_variable loader_cv_, saver_cv_;
  std::deque<std::string> to_load_;
  std::deque<Loaded> loaded_;
  std::deque<Save> to_save_, saved_;
  bool loader_busy_ = false, loader_stop_ = false, saver_busy_ = false, saver_stop_ = false;
  std::deque<std::pair<std::string, json>> events_;
  std::thread loader_, saver_;

  // Main thread only; declared last so that the managers go first (their callbacks use the above).
  std::uint64_t requests_ = 0;  // requests received (the users' recency)
  std::uint64_t passes_ = 0;    // decision passes so far (whose turns are taken first)
  std::deque<std::string> waiting_;  // users waiting for room, in arrival order (main thread only)
  bool stopping_ = false;       // finish(): users released now are not loaded again
  std::map<std::string, User> users_;
};

void run_serve(const ServeArgs& a) {
  on_stop_signals(on_stop_signal);
  fs::create_directories(fs::path(a.state_root) / "users");
  Server server(a);
  // The ready line (stdout, one JSON object): the endpoints as bound (a port given as * is resolved).
  std::cout << json{{"type", "ready"}, {"protocol", online::kProtocolVersion}, {"router", server.router_endpoint()},
                    {"pub", server.pub_endpoint()}, {"state_root", a.state_root}}
                   .dump()
            << std::endl;
  server.run();
  std::cerr << "grpo serve: stopping, saving every user\n";
  const int status = server.finish();
  std::cout << json{{"type", "summary"}, {"stopped", true}, {"refused_connections", server.refused_connections()},
                 {"failed_handshakes", server.failed_handshakes()},
                 {"forbidden_requests", server.forbidden_requests()}}
                   .dump()
            << std::endl;
  if (status != 0) throw std::runtime_error("a final checkpoint failed (see above)");
}

}  // namespace

void add_serve_command(CLI::App& app) {
  auto a = std::make_shared<ServeArgs>();
  auto& o = a->o;
  auto* cmd = app.add_subcommand("serve", "The emotion manager as a ZeroMQ service: many robots and users, one learner");
  cmd->add_option("--policy", o.policy_dir, "SFT policy directory (also the frozen reference)")
      ->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--init-adapters", o.init_adapters, "Adapters every new user starts from (e.g. models/default/grpo)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--state-root", a->state_root, "Directory of the users' states (STATE_ROOT/users/NAME)")->required();
  cmd->add_option("--router", a->router, "ROUTER endpoint for requests (tcp://*:5570 for other hosts; a port * picks a free one)")->capture_default_str();
  cmd->add_option("--pub", a->pub, "PUB endpoint for update events (topic update/USER/)")->capture_default_str();
  cmd->add_option("--max-users", a->max_users, "Users held in memory at once (each their adapters and state, on the one shared base)")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--admission-wait", a->admission_wait,
                  "Seconds a new user's requests wait for a held user to become idle when --max-users are held and all busy (0: too_many_users at once)")
      ->check(CLI::Range(0.0, 3600.0))
      ->capture_default_str();
  cmd->add_option("--max-batch", a->max_batch, "Pending turns decided in one pass, across users")->check(CLI::Range(1, 4096))->capture_default_str();
  cmd->add_option("--max-queue", a->max_queue, "Requests that may wait for one user (more: overloaded)")->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--curve-secret", a->curve_secret,
                  "The server's CURVE secret certificate (grpo keygen): requests and events encrypted, clients authenticated")
      ->check(CLI::ExistingFile);
  cmd->add_option("--clients", a->clients_dir, "With --curve-secret: a directory of NAME.key, the public certificate of user NAME")
      ->check(CLI::ExistingDirectory);
  add_learning_options(cmd, o);
  cmd->callback([a] {
    if (a->curve_secret.empty() != a->clients_dir.empty())
      throw std::invalid_argument("--curve-secret and --clients go together");
    if (a->o.sync_updates) throw std::invalid_argument("--sync-updates would make every decision wait: grpo serve runs updates in the background");
    run_serve(*a);
  });
}

}  // namespace grpo::apps
