#include "grpo/robot/executor.hpp"

#include "detail/text_util.hpp"

#include <cmath>
#include <ostream>

namespace grpo::robot {
namespace {

using grpo::detail::fixed;

std::string trimmed(double v) {  // 90, 0.5, -30.25
  std::string s = fixed(v, 2);
  while (!s.empty() && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s == "-0" ? "0" : s;
}

std::string signed_text(double v) { return (v > 0 ? "+" : "") + trimmed(v); }

const char* short_name(ActionKind k) {
  switch (k) {
    case ActionKind::kFace: return "face";
    case ActionKind::kSay: return "say";
    case ActionKind::kTurn: return "turn";
    case ActionKind::kDrive: return "drive";
    case ActionKind::kHead: return "head";
    case ActionKind::kLift: return "lift";
  }
  return "?";
}

}  // namespace

std::vector<TimedAction> timeline(const Behavior& b, const TimingOptions& timing) {
  std::vector<TimedAction> out;
  double t = 0;
  for (const auto& a : b.actions) {
    TimedAction s;
    s.start = t;
    s.action = a;
    switch (a.kind) {
      case ActionKind::kFace:
        s.duration = a.seconds;
        s.description = "image " + std::to_string(a.face);
        break;
      case ActionKind::kSay:
        s.duration = std::max(timing.speech_min_seconds, timing.speech_seconds_per_char * static_cast<double>(a.text.size()));
        s.description = "\"" + a.text + "\"";
        break;
      case ActionKind::kTurn:
        s.duration = a.rate > 0 ? std::abs(a.amount) / a.rate : 0;
        s.description = signed_text(a.amount) + " degrees at " + trimmed(a.rate) + " degrees/s";
        break;
      case ActionKind::kDrive:
        s.duration = a.rate > 0 ? std::abs(a.amount) / a.rate : 0;
        s.description = signed_text(a.amount) + " mm at " + trimmed(a.rate) + " mm/s";
        break;
      case ActionKind::kHead:
        s.duration = a.seconds;
        s.description = "to " + trimmed(a.amount) + " degrees";
        break;
      case ActionKind::kLift:
        s.duration = a.seconds;
        s.description = "to " + trimmed(100 * a.amount) + "% of its height";
        break;
    }
    t += s.duration;
    out.push_back(std::move(s));
  }
  return out;
}

std::string format_timeline(const std::vector<TimedAction>& steps) {
  std::string out;
  for (const auto& s : steps) {
    std::string kind = short_name(s.action.kind);
    kind.resize(6, ' ');
    std::string start = fixed(s.start, 2), dur = fixed(s.duration, 2);
    out += std::string(start.size() < 6 ? 6 - start.size() : 0, ' ') + start + " s  +" + dur + " s  " + kind + " " +
           s.description + "\n";
  }
  return out;
}

std::vector<TimedAction> DryRunExecutor::execute(const Behavior& behavior) {
  auto steps = timeline(behavior, timing_);
  out_ << format_timeline(steps);
  out_.flush();
  return steps;
}

}  // namespace grpo::robot
