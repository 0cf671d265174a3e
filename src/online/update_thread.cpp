#include "grpo/online/update_thread.hpp"

#include <utility>

namespace grpo::online {

UpdateThread::UpdateThread() : thread_([this] { run(); }) {}

UpdateThread::~UpdateThread() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void UpdateThread::post(std::function<void()> job) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(job));
  }
  cv_.notify_one();
}

std::size_t UpdateThread::queued() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queue_.size();
}

std::size_t UpdateThread::done() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return done_;
}

void UpdateThread::run() {
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    cv_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (queue_.empty()) return;  // stopping, nothing left
    auto job = std::move(queue_.front());
    queue_.pop_front();
    lock.unlock();
    try {
      job();
    } catch (...) {
    }
    lock.lock();
    ++done_;
  }
}

}  // namespace grpo::online
