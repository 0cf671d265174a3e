#pragma once
/// \file
/// Running a behaviour on a robot: its timeline and the executor interface, with the dry run that
/// prints what the robot would do (torch-free). The ZeroMQ executor for a pycozmo bridge builds on
/// the same timeline.
///
/// Actions run one after another, each waiting for the previous one to finish (as Cozmo's SDK
/// executors do with wait_for_completed): a face shows for its seconds, speech lasts by its length,
/// a turn |degrees| / speed, a drive |mm| / speed, head and lift moves their duration.
///
/// Example:
///
///     auto b = grpo::robot::parse_behavior("display_oled_face_image_face17_1 say_text_yay!_1_1 turn_in_place_90_180");
///     grpo::robot::DryRunExecutor robot(std::cout);
///     robot.execute(b);
///     //   0.00 s  +1.00 s  face   image 17
///     //   1.00 s  +0.40 s  say    "yay!"
///     //   1.40 s  +0.50 s  turn   +90 degrees at 180 degrees/s

#include "grpo/robot/behavior.hpp"

#include <iosfwd>
#include <string>
#include <vector>

namespace grpo::robot {

/// How long speech takes (Cozmo's voice; the ZeroMQ executor uses the WAV's real length instead).
struct TimingOptions {
  double speech_seconds_per_char = 0.07;
  double speech_min_seconds = 0.4;
};

/// One action placed in time.
struct TimedAction {
  double start = 0;         ///< seconds from the behaviour's start
  double duration = 0;      ///< seconds
  Action action;
  std::string description;  ///< readable: "turn +90 degrees at 180 degrees/s"
};

/// The behaviour's actions one after another with their durations.
std::vector<TimedAction> timeline(const Behavior& behavior, const TimingOptions& timing = TimingOptions());
/// One line per action: start, duration, kind, description (the dry run's output).
std::string format_timeline(const std::vector<TimedAction>& timeline);

/// Something that runs behaviours: a robot, a bridge to one, or the dry run.
class Executor {
 public:
  virtual ~Executor() = default;
  /// Runs `behavior` (clamped already) and returns what was executed, in order. Throws
  /// std::runtime_error when the robot cannot be reached.
  virtual std::vector<TimedAction> execute(const Behavior& behavior) = 0;
};

/// Prints the timeline to a stream and returns it; nothing moves.
class DryRunExecutor : public Executor {
 public:
  explicit DryRunExecutor(std::ostream& out, TimingOptions timing = TimingOptions()) : out_(out), timing_(timing) {}
  std::vector<TimedAction> execute(const Behavior& behavior) override;

 private:
  std::ostream& out_;
  TimingOptions timing_;
};

}  // namespace grpo::robot
