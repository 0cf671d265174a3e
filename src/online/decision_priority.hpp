#pragma once
// Decisions first: while any decision of this process computes, updates that yield pause at their
// next libtorch operation (private to src/online).
//
// On two cores a decision and an update that run at once each get about half of the machine, and
// the decision, which a person is waiting for, takes nearly twice as long. An update runs under
// UpdateYields; every decision (of any manager) runs under Deciding. The update then waits,
// before each operation it starts (forward, backward and optimizer alike), while a decision is
// computing: the decision has the cores, the update loses about one operation's time (a few
// milliseconds at base size) per decision. Nothing is waited on while a lock is held that a
// decision needs: only the update's passes yield, never its publish step.
//
// Decisions that never stop (a server under load) must not stop learning: an update waits at most
// kPauseAllowanceMs plus (1 / min_share - 1) times the time it has run, so that it keeps at least
// `min_share` of the wall time once that allowance is spent, running beside the decisions.

#include <cstdint>
#include <memory>

namespace grpo::online::detail {

/// While alive, a decision is computing.
class Deciding {
 public:
  Deciding();
  ~Deciding();
  Deciding(const Deciding&) = delete;
  Deciding& operator=(const Deciding&) = delete;
};

/// How long an update may wait for decisions before it has run at all (milliseconds).
constexpr double kPauseAllowanceMs = 1000;

/// While alive, on this thread, every libtorch operation first waits until no decision computes,
/// as long as the update keeps `min_share` (0 < min_share < 1) of the wall time since it began,
/// beyond kPauseAllowanceMs. Throws std::invalid_argument for a share outside (0, 1), and
/// std::logic_error when this thread already has one.
class UpdateYields {
 public:
  explicit UpdateYields(double min_share);
  ~UpdateYields();
  UpdateYields(const UpdateYields&) = delete;
  UpdateYields& operator=(const UpdateYields&) = delete;
  /// Milliseconds this thread has waited for decisions since this object was made.
  double paused_ms() const;
  /// Times it waited.
  std::int64_t pauses() const;

  struct Scope;  // when it began, its share, its waits (the observer in the .cpp reads it)

 private:
  std::uint64_t handle_;
  std::unique_ptr<Scope> scope_;
};

/// Decisions computing in this process now.
int decisions_computing();

}  // namespace grpo::online::detail
