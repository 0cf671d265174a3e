#include "online/decision_priority.hpp"

#include <ATen/record_function.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <stdexcept>
#include <string>

namespace grpo::online::detail {

using Clock = std::chrono::steady_clock;

struct UpdateYields::Scope {
  Clock::time_point start = Clock::now();
  double min_share = 1;
  double paused_ms = 0;
  std::int64_t pauses = 0;
};

namespace {

std::atomic<int> computing{0};
std::mutex mutex;
std::condition_variable idle;

thread_local UpdateYields::Scope* current = nullptr;

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::unique_ptr<at::ObserverContext> wait_for_decisions(const at::RecordFunction&) {
  auto* scope = current;
  if (scope == nullptr || computing.load(std::memory_order_acquire) == 0) return nullptr;
  const auto now = Clock::now();
  const double running = ms_between(scope->start, now) - scope->paused_ms;
  // The pause this update may still take: the allowance, plus (1 / share - 1) x its running time.
  const double budget = kPauseAllowanceMs + (1.0 / scope->min_share - 1.0) * running - scope->paused_ms;
  if (budget <= 0) return nullptr;  // it has waited its part: it runs beside the decisions now
  {
    std::unique_lock<std::mutex> lock(mutex);
    idle.wait_for(lock, std::chrono::duration<double, std::milli>(budget),
                  [] { return computing.load(std::memory_order_acquire) == 0; });
  }
  scope->paused_ms += ms_between(now, Clock::now());
  ++scope->pauses;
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

UpdateYields::UpdateYields(double min_share) : handle_(0), scope_(std::make_unique<Scope>()) {
  if (!(min_share > 0 && min_share < 1))
    throw std::invalid_argument("an update's share of the time while decisions run must be in (0, 1), got " +
                                std::to_string(min_share));
  if (current != nullptr) throw std::logic_error("this thread already yields to decisions");
  scope_->min_share = min_share;
  current = scope_.get();
  handle_ = at::addThreadLocalCallback(at::RecordFunctionCallback(wait_for_decisions).needsInputs(false));
}

UpdateYields::~UpdateYields() {
  at::removeCallback(handle_);
  current = nullptr;
}

double UpdateYields::paused_ms() const { return scope_->paused_ms; }
std::int64_t UpdateYields::pauses() const { return scope_->pauses; }

int decisions_computing() { return computing.load(std::memory_order_acquire); }

}  // namespace grpo::online::detail
