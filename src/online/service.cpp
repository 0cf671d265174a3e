#include "grpo/online/service.hpp"

#include "detail/text_util.hpp"
#include "grpo/online/session.hpp"
#include "grpo/online/shared_base.hpp"
#include "grpo/online/update_thread.hpp"

#include <malloc.h>

#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

namespace grpo::online {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

ServiceOptions checked(ServiceOptions o) {
  if (o.state_root.empty()) throw std::invalid_argument("ServiceOptions::state_root is empty");
  if (o.max_users < 1) throw std::invalid_argument("ServiceOptions::max_users must be at least 1, got " + std::to_string(o.max_users));
  if (o.max_batch < 1) throw std::invalid_argument("ServiceOptions::max_batch must be at least 1, got " + std::to_string(o.max_batch));
  if (o.max_queue < 1) throw std::invalid_argument("ServiceOptions::max_queue must be at least 1, got " + std::to_string(o.max_queue));
  if (!std::isfinite(o.admission_wait_s) || o.admission_wait_s < 0)
    throw std::invalid_argument("ServiceOptions::admission_wait_s must be a finite number of seconds >= 0");
  if (o.online.sync_updates)
    throw std::invalid_argument("OnlineOptions::sync_updates would make every decision wait: the service runs updates in the background");
  return o;
}

json error_for(const std::string& id, const std::string& user, const std::string& code, const std::string& message) {
  auto j = error_reply(id, 0, code, message);
  j["user"] = user;
  return j;
}

constexpr const char* kStopping = "the service is stopping";

}  // namespace

struct Service::Impl {
  // One request waiting to be served.
  struct Pending {
    std::uint64_t ticket = 0;
    Request request;
  };

  struct User {
    std::unique_ptr<EmotionManager> manager;
    bool admitted = true;  // false: waiting for room (max_users held, none idle), not held
    std::chrono::steady_clock::time_point waiting_since;
    bool loading = true;
    bool releasing = false;       // being saved and closed on the saver thread (manager moved there)
    int saves_in_flight = 0;      // save requests on the saver thread (they hold the manager)
    std::uint64_t last_used = 0;  // request counter at this user's latest request
    std::deque<Pending> queue;
  };

  struct Loaded {
    std::string name;
    std::unique_ptr<EmotionManager> manager;
    std::string error;
  };

  // A save (manager set, replied to) or a release (released set: finished, then destroyed there).
  struct Save {
    std::uint64_t ticket = 0;
    std::string id, user;
    EmotionManager* manager = nullptr;
    json reply;
    std::unique_ptr<EmotionManager> released;
    std::string release_error;
  };

  explicit Impl(ServiceOptions o)
      : options(checked(std::move(o))), learner(std::make_shared<UpdateThread>()),
        base(SharedBase::load(options.online)) {
    fs::create_directories(fs::path(options.state_root) / "users");
    loader = std::thread([this] { load_loop(); });
    saver = std::thread([this] { save_loop(); });
  }

  ~Impl() {
    {
      std::lock_guard<std::mutex> lock(mutex);
      loader_stop = saver_stop = true;
    }
    loader_cv.notify_all();
    saver_cv.notify_all();
    if (loader.joinable()) loader.join();
    if (saver.joinable()) saver.join();
    // The managers finish (their updates' callbacks still reach events and mutex) before anything
    // else goes.
    users.clear();
  }

  void notice(const std::string& line) const {
    if (options.on_notice) options.on_notice(line);
  }
  void reply(std::uint64_t ticket, json j) { out.push_back({ticket, std::move(j)}); }
  void refuse(const Pending& p, const std::string& user, const std::string& code, const std::string& message) {
    reply(p.ticket, error_for(p.request.id, user, code, message));
  }
  // Someone finished something: a blocked wait() looks again.
  void done_locked() {
    ++finished;
    work_cv.notify_all();
  }

  // ---- loading users off the transport's thread
  void load_loop() {
    std::unique_lock<std::mutex> lock(mutex);
    for (;;) {
      loader_cv.wait(lock, [&] { return loader_stop || !to_load.empty(); });
      if (to_load.empty()) return;
      const auto name = to_load.front();
      to_load.pop_front();
      loader_busy = true;
      lock.unlock();
      Loaded result{name, nullptr, ""};
      try {
        auto o = options.online;
        o.state_dir = (fs::path(options.state_root) / "users" / name).string();
        o.seed = user_seed(options.online.seed, name);
        o.update_thread = learner;
        o.shared_base = base;
        result.manager = std::make_unique<EmotionManager>(o);
        result.manager->on_update([this, name](const UpdateReport& r) {
          auto j = update_event(r);
          j["user"] = name;
          std::lock_guard<std::mutex> l(mutex);
          events.push_back({name, std::move(j)});
          done_locked();
        });
      } catch (const std::exception& e) {
        result.error = detail::first_line(e.what());
      }
      lock.lock();
      loaded.push_back(std::move(result));
      loader_busy = false;
      loader_cv.notify_all();
      done_locked();
    }
  }

  void take_loaded() {
    std::deque<Loaded> done;
    {
      std::lock_guard<std::mutex> lock(mutex);
      done.swap(loaded);
    }
    for (auto& l : done) {
      auto& u = users[l.name];
      u.loading = false;
      u.manager = std::move(l.manager);
      if (u.manager) {
        notice("user " + l.name + " ready (session " + std::to_string(u.manager->open_report().session) + ", " +
               std::to_string(u.manager->stats().updates) + " updates)");
        continue;
      }
      // A state that cannot be opened: every waiting request gets why, and the user is not held
      // (a later request tries again; it does not count against max_users).
      notice("user " + l.name + ": " + l.error);
      for (auto& p : u.queue) refuse(p, l.name, "internal", "user state: " + l.error);
      users.erase(l.name);
    }
  }

  // ---- saves and releases off the transport's thread (save() may wait for an update)
  void save_loop() {
    std::unique_lock<std::mutex> lock(mutex);
    for (;;) {
      saver_cv.wait(lock, [&] { return saver_stop || !to_save.empty(); });
      if (to_save.empty()) return;
      auto job = std::move(to_save.front());
      to_save.pop_front();
      saver_busy = true;
      lock.unlock();
      if (job.released) release_now(job);
      else save_now(job);
      lock.lock();
      saved.push_back(std::move(job));
      saver_busy = false;
      saver_cv.notify_all();
      done_locked();
    }
  }

  void release_now(Save& job) {
    try {
      job.release_error = job.released->finish().checkpoint_error;
    } catch (const std::exception& e) {
      job.release_error = e.what();
    }
    job.released.reset();  // the user's memory goes now, off the transport's thread
    // glibc keeps the freed pages of a released user inside its heaps; without handing them back,
    // the resident size ratchets up with every user that comes and goes. Every 4th release:
    // trimming after each one slowed the round trips (docs/performance.md).
    if (++releases_done % 4 == 0) ::malloc_trim(0);
  }

  static void save_now(Save& job) {
    try {
      job.manager->save();
      job.reply = save_reply(*job.manager);
    } catch (const std::exception& e) {
      job.reply = error_reply_for(e, "", 0);
    }
    if (!job.id.empty()) job.reply["id"] = job.id;
    job.reply["user"] = job.user;
  }

  void take_saved() {
    std::deque<Save> done;
    {
      std::lock_guard<std::mutex> lock(mutex);
      done.swap(saved);
    }
    for (auto& s : done) {
      auto it = users.find(s.user);
      if (s.manager == nullptr) {  // a release
        if (it != users.end()) released(it, s.release_error);
        continue;
      }
      if (it != users.end()) --it->second.saves_in_flight;
      reply(s.ticket, std::move(s.reply));
    }
  }

  void post_save(Save job) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      to_save.push_back(std::move(job));
    }
    saver_cv.notify_all();
  }

  // ---- max_users: the least recently used idle user makes room
  // Idle: loaded, nothing queued or saving, no turn waiting for its answer, no update running.
  bool release_idle_user() {
    auto best = users.end();
    for (auto it = users.begin(); it != users.end(); ++it) {
      const auto& u = it->second;
      if (u.loading || u.releasing || !u.manager || !u.queue.empty() || u.saves_in_flight > 0) continue;
      const auto s = u.manager->stats();
      if (s.pending > 0 || s.update_running) continue;
      if (best == users.end() || u.last_used < best->second.last_used) best = it;
    }
    if (best == users.end()) return false;
    best->second.releasing = true;
    notice("releasing user " + best->first + " (least recently used idle user, --max-users " + std::to_string(options.max_users) + ")");
    Save job;
    job.user = best->first;
    job.released = std::move(best->second.manager);
    post_save(std::move(job));
    return true;
  }

  void released(std::map<std::string, User>::iterator it, const std::string& error) {
    auto& u = it->second;
    u.releasing = false;
    if (!error.empty()) notice("user " + it->first + ": the checkpoint at release failed: " + detail::first_line(error));
    if (!u.queue.empty() && stopping) {
      for (auto& p : u.queue) refuse(p, it->first, "internal", kStopping);
      u.queue.clear();
    }
    if (u.queue.empty()) {
      users.erase(it);
      return;
    }
    // They came back while being released: load them again, within max_users (they count now), or
    // wait for room like a new user.
    if (held_users() > options.max_users && !release_idle_user()) {
      if (options.admission_wait_s <= 0) {
        refuse_all(it, 0);
        return;
      }
      wait_for_room(it);
      return;
    }
    start_loading(it);
  }

  int held_users() const {
    int n = 0;
    for (const auto& [name, u] : users) n += u.releasing || !u.admitted ? 0 : 1;
    return n;
  }
  bool room_for_one() { return held_users() < options.max_users || release_idle_user(); }

  void start_loading(std::map<std::string, User>::iterator it) {
    it->second.admitted = true;
    it->second.loading = true;
    {
      std::lock_guard<std::mutex> lock(mutex);
      to_load.push_back(it->first);
    }
    loader_cv.notify_all();
  }

  // ---- admission_wait_s: a user who finds no room waits, in arrival order, for a held user to
  // become idle (an answered turn, an update done); only their own requests wait.
  void wait_for_room(std::map<std::string, User>::iterator it) {
    it->second.admitted = false;
    it->second.loading = false;
    it->second.waiting_since = std::chrono::steady_clock::now();
    waiting.push_back(it->first);
  }

  // too_many_users' message; waited_s > 0: how long the user waited for room.
  std::string no_room_message(double waited_s) const {
    char waited_for[64] = "";
    if (waited_s > 0) std::snprintf(waited_for, sizeof(waited_for), " for %.1f s (--admission-wait)", waited_s);
    return "this server holds " + std::to_string(options.max_users) + " users (--max-users) and none was idle" + waited_for +
           " (each has requests, turns waiting for answers, or an update)";
  }

  void refuse_all(std::map<std::string, User>::iterator it, double waited_s) {
    for (auto& p : it->second.queue) refuse(p, it->first, "too_many_users", no_room_message(waited_s));
    users.erase(it);
  }

  void admit_waiting() {
    while (!waiting.empty()) {
      const auto it = users.find(waiting.front());
      if (it == users.end() || it->second.admitted) {
        waiting.pop_front();
        continue;
      }
      if (!room_for_one()) break;
      waiting.pop_front();
      start_loading(it);
    }
    const auto now = std::chrono::steady_clock::now();
    for (auto w = waiting.begin(); w != waiting.end();) {
      const auto it = users.find(*w);
      if (it == users.end()) {
        w = waiting.erase(w);
        continue;
      }
      const double waited = std::chrono::duration<double>(now - it->second.waiting_since).count();
      if (waited < options.admission_wait_s) {
        ++w;
        continue;
      }
      refuse_all(it, waited);
      w = waiting.erase(w);
    }
  }

  // ---- requests
  void submit(std::uint64_t ticket, const std::string& name, Request request) {
    Pending p{ticket, std::move(request)};
    if (stopping) return refuse(p, name, "internal", kStopping);
    if (!is_user_name(name))
      return refuse(p, name, "bad_request",
                    "bad user name \"" + name + "\" (1..64 letters, digits, '.', '_', '-'; not starting with '.')");
    auto it = users.find(name);
    if (it == users.end()) {
      // Behind anyone already waiting for room: admitted in arrival order.
      const bool room = waiting.empty() && room_for_one();
      if (!room && options.admission_wait_s <= 0) return refuse(p, name, "too_many_users", no_room_message(0));
      it = users.emplace(name, User{}).first;
      if (room) start_loading(it);
      else wait_for_room(it);
    }
    if (static_cast<int>(it->second.queue.size()) >= options.max_queue)
      return refuse(p, name, "overloaded", std::to_string(options.max_queue) + " requests already wait for this user (--max-queue)");
    it->second.last_used = ++requests;
    it->second.queue.push_back(std::move(p));
  }

  // Every held user's queue, in order: answers, saves and stats as they come; the turns at the
  // heads of the queues decided together, until every queue is empty.
  void serve_queues() {
    for (;;) {
      std::vector<std::string> deciding;  // users whose next request is a turn
      for (auto& [name, u] : users) {
        if (u.loading || !u.manager) continue;
        while (!u.queue.empty() && u.queue.front().request.type != RequestType::kTurn) {
          if (u.queue.front().request.type == RequestType::kFeedback) {
            answer_all(name, u);
          } else {
            serve_one(name, u, u.queue.front());
            u.queue.pop_front();
          }
        }
        if (!u.queue.empty()) deciding.push_back(name);
      }
      if (deciding.empty()) return;
      decide_turns(deciding);
    }
  }

  // One pass: up to max_batch turns from the heads of these users' queues, taken one per user in
  // turn (the first user taken rotates from pass to pass, so that nobody's turns always wait for
  // the next one). A user whose turns are refused together (one of them is) gets them decided one by
  // one, so that each gets its own reply.
  void decide_turns(const std::vector<std::string>& deciding) {
    std::map<std::string, std::vector<Pending>> taken;
    std::size_t count = 0;
    const auto n = deciding.size();
    const auto start = static_cast<std::size_t>(passes++ % n);
    const auto batch = static_cast<std::size_t>(options.max_batch);
    for (bool more = true; more && count < batch;) {
      more = false;
      for (std::size_t k = 0; k < n && count < batch; ++k) {
        const auto& name = deciding[(start + k) % n];
        auto& q = users.at(name).queue;
        if (q.empty() || q.front().request.type != RequestType::kTurn) continue;
        taken[name].push_back(std::move(q.front()));
        q.pop_front();
        ++count;
        more = true;
      }
    }
    std::vector<ManagerTurns> work;
    for (const auto& [name, turns] : taken) {
      ManagerTurns m{users.at(name).manager.get(), {}};
      for (const auto& p : turns)
        m.turns.push_back({p.request.human, p.request.has_robot ? std::optional<std::string>(p.request.robot) : std::nullopt,
                           p.request.id});
      work.push_back(std::move(m));
    }
    const auto outcomes = decide_across(work);
    std::size_t i = 0;
    for (auto& [name, turns] : taken) {
      const auto& outcome = outcomes[i++];
      if (!outcome.error) {
        for (std::size_t t = 0; t < turns.size(); ++t) {
          auto j = decision_reply(outcome.decisions[t]);
          j["user"] = name;
          reply(turns[t].ticket, std::move(j));
        }
        continue;
      }
      try {
        std::rethrow_exception(outcome.error);
      } catch (const OnlineError& e) {  // nothing of theirs was decided
        if (turns.size() == 1) refuse(turns[0], name, e.code(), e.what());
        else
          for (auto& p : turns) serve_one(name, users.at(name), p);
      } catch (const std::exception& e) {
        for (auto& p : turns) refuse(p, name, "internal", detail::first_line(e.what()));
      } catch (...) {
        for (auto& p : turns) refuse(p, name, "internal", "an unknown error");
      }
    }
  }

  // The answers at the head of a user's queue, taken together: one log sync makes them durable.
  void answer_all(const std::string& name, User& u) {
    std::vector<Pending> answers;
    while (!u.queue.empty() && u.queue.front().request.type == RequestType::kFeedback) {
      answers.push_back(std::move(u.queue.front()));
      u.queue.pop_front();
    }
    std::vector<NumberedRequest> requests;
    for (const auto& p : answers) requests.push_back({p.request, 0});
    const auto replies = ProtocolSession(*u.manager).answer(requests);
    for (std::size_t i = 0; i < answers.size(); ++i) {
      auto j = replies[i];
      j["user"] = name;
      if (answers.size() > 1 && j.at("type") == "ack") j["batch"] = answers.size();
      reply(answers[i].ticket, std::move(j));
    }
  }

  void serve_one(const std::string& name, User& u, Pending& p) {
    if (p.request.type == RequestType::kSave) {
      // save() waits for the user's update, which may queue behind other users' on the one update
      // thread: it runs on the saver thread, and its ack comes when it is done.
      Save job;
      job.ticket = p.ticket;
      job.id = p.request.id;
      job.user = name;
      job.manager = u.manager.get();
      ++u.saves_in_flight;
      post_save(std::move(job));
      return;
    }
    auto j = ProtocolSession(*u.manager).serve({p.request, 0});
    j["user"] = name;
    reply(p.ticket, std::move(j));
  }

  std::vector<ServiceReply> pump() {
    {
      std::lock_guard<std::mutex> lock(mutex);
      pumped = finished;
    }
    take_loaded();
    take_saved();
    admit_waiting();
    serve_queues();
    std::vector<ServiceReply> r;
    r.swap(out);
    return r;
  }

  ServiceFinish finish() {
    ServiceFinish f;
    if (stopping) return f;
    stopping = true;
    for (const auto& name : waiting) {
      const auto it = users.find(name);
      if (it == users.end()) continue;
      for (auto& p : it->second.queue) refuse(p, name, "internal", kStopping);
      users.erase(it);
    }
    waiting.clear();
    {
      std::unique_lock<std::mutex> lock(mutex);
      loader_cv.wait(lock, [&] { return to_load.empty() && !loader_busy; });
      saver_cv.wait(lock, [&] { return to_save.empty() && !saver_busy; });
    }
    take_loaded();
    take_saved();
    for (auto& [name, u] : users) {
      for (auto& p : u.queue) refuse(p, name, "internal", kStopping);
      u.queue.clear();
      if (!u.manager) continue;
      const auto s = u.manager->finish();
      if (!s.checkpoint_error.empty()) {
        notice("user " + name + ": the final checkpoint failed: " + s.checkpoint_error);
        f.failed_checkpoints.push_back(name + ": " + s.checkpoint_error);
      }
    }
    users.clear();  // the states' locks go with their managers: another process may open them now
    f.replies.swap(out);
    return f;
  }

  const ServiceOptions options;
  std::shared_ptr<UpdateThread> learner;
  std::shared_ptr<const SharedBase> base;  // every user's frozen weights, one copy
  std::uint64_t releases_done = 0;         // saver thread only

  std::mutex mutex;  // guards what follows, up to the threads
  std::condition_variable loader_cv, saver_cv, work_cv;
  std::deque<std::string> to_load;
  std::deque<Loaded> loaded;
  std::deque<Save> to_save, saved;
  bool loader_busy = false, loader_stop = false, saver_busy = false, saver_stop = false;
  std::vector<UserEvent> events;
  std::uint64_t finished = 0;  // loads, saves, releases and updates done (wait() watches it)
  std::uint64_t pumped = 0;    // `finished` when pump() last looked
  std::thread loader, saver;

  // The transport's thread only; declared last so that the managers go first (their callbacks use
  // the above).
  std::vector<ServiceReply> out;     // replies made since the last pump()
  std::uint64_t requests = 0;        // requests taken (the users' recency)
  std::uint64_t passes = 0;          // decision passes so far (whose turns are taken first)
  std::deque<std::string> waiting;   // users waiting for room, in arrival order
  bool stopping = false;             // finish(): users released now are not loaded again
  std::map<std::string, User> users;
};

Service::Service(ServiceOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}

Service::~Service() {
  try {
    impl_->finish();
  } catch (...) {  // a destructor does not throw; finish() shows the errors
  }
}

void Service::submit(std::uint64_t ticket, const std::string& user, Request request) {
  impl_->submit(ticket, user, std::move(request));
}

std::vector<ServiceReply> Service::pump() { return impl_->pump(); }

std::vector<UserEvent> Service::take_events() {
  std::vector<UserEvent> e;
  std::lock_guard<std::mutex> lock(impl_->mutex);
  e.swap(impl_->events);
  return e;
}

void Service::wait(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(impl_->mutex);
  impl_->work_cv.wait_for(lock, timeout, [&] { return impl_->finished != impl_->pumped || !impl_->events.empty(); });
}

int Service::held_users() const { return impl_->held_users(); }

ServiceFinish Service::finish() { return impl_->finish(); }

}  // namespace grpo::online
