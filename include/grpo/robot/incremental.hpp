#pragma once
/// \file
/// Incremental units and a small typed module graph, after Retico (torch-free, header-only).
///
/// An `IncrementalUnit<T>` carries a payload of type T, the module that made it, the unit it follows
/// (`previous`), the one it is grounded in, and the `committed` / `revoked` flags. Modules exchange
/// `Update<T>`s: a unit and what happened to it (add, update, revoke, commit; grpo::robot::UpdateType,
/// the same four as Retico's wire format). A `Module<In, Out>` runs on its own thread with a queue:
/// the updates it receives are processed in order, one at a time, off the sender's thread; the
/// updates it emits go to every subscriber. Speech recognition, for example, adds one unit per
/// word, may revoke one, and commits at the end of the utterance.
///
/// Example: an utterance module that waits for the commit (as Retico's language-model module does).
///
///     class Utterances : public grpo::robot::Module<std::string, std::string> {
///      public:
///       Utterances() : Module("utterances") {}
///       ~Utterances() override { stop(); }
///      protected:
///       void process(const grpo::robot::Update<std::string>& u) override {
///         if (u.type == grpo::robot::UpdateType::kAdd) words_.push_back(u.unit);
///         if (u.type == grpo::robot::UpdateType::kRevoke) remove(u.unit.id);
///         if (u.type == grpo::robot::UpdateType::kCommit) emit_committed(join(words_), u.unit.id);
///       }
///     };
///     asr.subscribe(utterances);   // Retico: utterances.subscribe(asr)
///     utterances.start();
///
/// Subscribers are held by reference: they must outlive the modules that feed them (stop the
/// pipeline from its source to its sink). A derived module calls stop() in its destructor.

#include "grpo/robot/retico_wire.hpp"

#include <atomic>
#include <condition_variable>
#include <cstdio>
#include <exception>
#include <stdexcept>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace grpo::robot {

/// Ids of incremental units: unique in the process, increasing, never 0.
inline std::uint64_t next_iu_id() {
  static std::atomic<std::uint64_t> counter{0};
  return ++counter;
}

template <class T>
struct IncrementalUnit {
  std::uint64_t id = 0;
  std::string creator;            ///< the module's name
  std::uint64_t previous = 0;     ///< the unit this one follows (0: none)
  std::uint64_t grounded_in = 0;  ///< the unit this one answers to (0: none)
  T payload{};
  bool committed = false;
  bool revoked = false;
};

template <class T>
struct Update {
  UpdateType type = UpdateType::kAdd;
  IncrementalUnit<T> unit;
};

/// Receives updates of type T (thread-safe in every implementation here).
template <class T>
class Sink {
 public:
  virtual ~Sink() = default;
  virtual void receive(const Update<T>& update) = 0;
};

/// Makes units of type T and sends their updates to its subscribers.
template <class T>
class Source {
 public:
  explicit Source(std::string name) : name_(std::move(name)) {}
  virtual ~Source() = default;
  const std::string& name() const { return name_; }

  /// Adds a subscriber (before the pipeline runs).
  void subscribe(Sink<T>& sink) {
    std::lock_guard<std::mutex> lock(subscribers_mutex_);
    subscribers_.push_back(&sink);
  }

  /// A new unit following the last one this source made.
  IncrementalUnit<T> create(T payload, std::uint64_t grounded_in = 0) {
    IncrementalUnit<T> u;
    u.id = next_iu_id();
    u.creator = name_;
    u.previous = last_id_.exchange(u.id);
    u.grounded_in = grounded_in;
    u.payload = std::move(payload);
    return u;
  }

  /// Sends one update to every subscriber (revoke and commit set the unit's flag).
  void emit(UpdateType type, IncrementalUnit<T> unit) {
    if (type == UpdateType::kRevoke) unit.revoked = true;
    if (type == UpdateType::kCommit) unit.committed = true;
    std::vector<Sink<T>*> to;
    {
      std::lock_guard<std::mutex> lock(subscribers_mutex_);
      to = subscribers_;
    }
    const Update<T> update{type, std::move(unit)};
    for (auto* s : to) s->receive(update);
  }
  /// create() + emit(kAdd); returns the unit (to revoke or commit it later).
  IncrementalUnit<T> add(T payload, std::uint64_t grounded_in = 0) {
    auto u = create(std::move(payload), grounded_in);
    emit(UpdateType::kAdd, u);
    return u;
  }
  /// A unit added and committed at once (a finished result: an utterance, a decision).
  IncrementalUnit<T> emit_committed(T payload, std::uint64_t grounded_in = 0) {
    auto u = create(std::move(payload), grounded_in);
    emit(UpdateType::kAdd, u);
    emit(UpdateType::kCommit, u);
    return u;
  }

 private:
  std::string name_;
  std::atomic<std::uint64_t> last_id_{0};
  std::mutex subscribers_mutex_;
  std::vector<Sink<T>*> subscribers_;
};

/// A stage: receives In updates into its queue, processes them on its own thread, emits Out.
/// An exception thrown by process() is kept (errors()) and the module goes on with the next update.
template <class In, class Out>
class Module : public Sink<In>, public Source<Out> {
 public:
  explicit Module(std::string name) : Source<Out>(std::move(name)) {}
  /// A module must be stopped before it is destroyed, from the derived class's destructor at the
  /// latest (by then ~Module could no longer call the derived process()); one still running here is
  /// a programming error, reported on stderr before std::terminate.
  ~Module() override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (thread_.joinable()) {
      std::fprintf(stderr, "grpo::robot::Module '%s' destroyed while running: call stop() in the derived destructor\n",
                   this->name().c_str());
      std::terminate();
    }
  }
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  void start() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (thread_.joinable()) return;
    stopping_ = false;
    thread_ = std::thread([this] { run(); });
  }
  /// Processes what is queued, then stops the thread. Idempotent; not from the module's own thread
  /// (std::logic_error).
  void stop() {
    std::thread t;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!thread_.joinable()) return;
      if (thread_.get_id() == std::this_thread::get_id())
        throw std::logic_error("module " + this->name() + ": stop() from its own thread");
      stopping_ = true;
      t = std::move(thread_);
    }
    cv_.notify_all();
    t.join();
  }
  /// Waits until everything received so far is processed; returns at once when the module is not
  /// running (nothing would process it). Not from the module's own thread (std::logic_error).
  void drain() {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!thread_.joinable()) return;
    if (thread_.get_id() == std::this_thread::get_id())
      throw std::logic_error("module " + this->name() + ": drain() from its own thread");
    idle_cv_.wait(lock, [&] { return (queue_.empty() && !busy_) || !thread_.joinable(); });
  }
  void receive(const Update<In>& update) override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      queue_.push_back(update);
    }
    cv_.notify_one();
  }
  /// What process() threw, one line each ("module NAME: ...").
  std::vector<std::string> errors() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return errors_;
  }

 protected:
  /// Handles one update, on the module's thread.
  virtual void process(const Update<In>& update) = 0;

 private:
  void run() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) {
        idle_cv_.notify_all();
        return;  // stopping, nothing left
      }
      auto update = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
      lock.unlock();
      std::string error;
      try {
        process(update);
      } catch (const std::exception& e) {
        error = "module " + this->name() + ": " + e.what();
      }
      lock.lock();
      if (!error.empty()) errors_.push_back(std::move(error));
      busy_ = false;
      if (queue_.empty()) idle_cv_.notify_all();
    }
  }

  mutable std::mutex mutex_;
  std::condition_variable cv_, idle_cv_;
  std::deque<Update<In>> queue_;
  bool stopping_ = false, busy_ = false;
  std::vector<std::string> errors_;
  std::thread thread_;
};

/// A sink that calls a function (for the end of a pipeline and for tests); thread-safe.
template <class T>
class CallbackSink : public Sink<T> {
 public:
  explicit CallbackSink(std::function<void(const Update<T>&)> f) : f_(std::move(f)) {}
  void receive(const Update<T>& update) override {
    std::lock_guard<std::mutex> lock(mutex_);
    f_(update);
  }

 private:
  std::mutex mutex_;
  std::function<void(const Update<T>&)> f_;
};

}  // namespace grpo::robot
