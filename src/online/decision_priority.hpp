#pragma once
// Decisions first: while any decision of this process computes, updates that yield pause at their
// next libtorch operation (private to src/online).
//
// On two cores a decision and an update that run at once each get about half of the machine, and
// the decision, which a person is waiting for, takes nearly twice as long. An update runs under
// UpdateYields; every decision (of any manager) runs under Deciding. The update then waits,
// before each operation it starts (forward, backward and optimizer alike), until no decision is
// computing: the decision has the cores, the update loses at most one operation's time (a few
// milliseconds at base size) per decision. Nothing is waited on while a lock is held that a
// decision needs: only the update's passes yield, never its publish step.

#include <cstdint>

namespace grpo::online::detail {

/// While alive, a decision is computing.
class Deciding {
 public:
  Deciding();
  ~Deciding();
  Deciding(const Deciding&) = delete;
  Deciding& operator=(const Deciding&) = delete;
};

/// While alive, on this thread, every libtorch operation first waits until no decision computes.
class UpdateYields {
 public:
  UpdateYields();
  ~UpdateYields();
  UpdateYields(const UpdateYields&) = delete;
  UpdateYields& operator=(const UpdateYields&) = delete;
  /// Milliseconds this thread has waited for decisions since this object was made.
  double paused_ms() const;
  /// Times it waited.
  std::int64_t pauses() const;

 private:
  std::uint64_t handle_;
  double paused_before_;
  std::int64_t pauses_before_;
};

/// Decisions computing in this process now.
int decisions_computing();

}  // namespace grpo::online::detail
