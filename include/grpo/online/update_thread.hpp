#pragma once
/// \file
/// One thread that runs the GRPO updates of several emotion managers (torch-free).
///
/// Each EmotionManager normally has its own update thread. A service with many users (`grpo serve`:
/// one manager per user) gives them one shared `UpdateThread` instead, through
/// `OnlineOptions::update_thread`: updates then run one at a time, in the order they became due, so
/// that however many users answer at once, one core does the learning and the others keep deciding.
///
///     auto learner = std::make_shared<grpo::online::UpdateThread>();
///     grpo::online::OnlineOptions a = options_for("ann"), b = options_for("ben");
///     a.update_thread = b.update_thread = learner;
///     grpo::online::EmotionManager ann(a), ben(b);   // their updates queue on `learner`
///
/// A manager waits for its own queued update in save() and finish(), so the thread must outlive the
/// managers that use it (a shared_ptr in their options keeps it alive).

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

namespace grpo::online {

class UpdateThread {
 public:
  UpdateThread();
  /// Runs what is still queued, then joins the thread.
  ~UpdateThread();
  UpdateThread(const UpdateThread&) = delete;
  UpdateThread& operator=(const UpdateThread&) = delete;

  /// Queues a job; it runs after the jobs queued before it. A job that throws is dropped (the
  /// managers' jobs never throw: an update that fails is reported as discarded).
  void post(std::function<void()> job);
  /// Jobs queued and not yet started.
  std::size_t queued() const;
  /// Jobs finished so far.
  std::size_t done() const;

 private:
  void run();

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  std::size_t done_ = 0;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace grpo::online
