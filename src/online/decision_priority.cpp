#include "online/decision_priority.hpp"

#include <ATen/record_function.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>

namespace grpo::online::detail {
namespace {

std::atomic<int> computing{0};
std::mutex mutex;
std::condition_variable idle;

thread_local double paused_total_ms = 0;
thread_local std::int64_t pauses_total = 0;

std::unique_ptr<at::ObserverContext> wait_for_decisions(const at::RecordFunction&) {
  if (computing.load(std::memory_order_acquire) == 0) return nullptr;
  const auto t0 = std::chrono::steady_clock::now();
  {
    std::unique_lock<std::mutex> lock(mutex);
    idle.wait(lock, [] { return computing.load(std::memory_order_acquire) == 0; });
  }
  paused_total_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ++pauses_total;
  return nullptr;
}

}  // namespace

Deciding::Deciding() { computing.fetch_add(1, std::memory_order_acq_rel); }

Deciding::~Deciding() {
  if (computing.fetch_sub(1, std::memory_order_acq_rel) == 1) {
    { std::lock_guard<std::mutex> lock(mutex); }  // a waiter checks under the lock: no lost wake-up
    idle.notify_all();
  }
}

UpdateYields::UpdateYields()
    : handle_(at::addThreadLocalCallback(at::RecordFunctionCallback(wait_for_decisions).needsInputs(false))),
      paused_before_(paused_total_ms),
      pauses_before_(pauses_total) {}

UpdateYields::~UpdateYields() { at::removeCallback(handle_); }

double UpdateYields::paused_ms() const { return paused_total_ms - paused_before_; }
std::int64_t UpdateYields::pauses() const { return pauses_total - pauses_before_; }

int decisions_computing() { return computing.load(std::memory_order_acquire); }

}  // namespace grpo::online::detail
