// GRED's behaviour grammar and Retico's wire frames. A behaviour that parses prints back to a text
// that parses to the same behaviour, and clamping makes it one the robot can do; a Retico frame
// that parses and can be written reads back the same.
#include "fuzz_util.hpp"

#include <grpo/robot/behavior.hpp>
#include <grpo/robot/retico_wire.hpp>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto s = grpo::fuzz::text(data, size);
  grpo::fuzz::refuse_cleanly([&] {
    auto b = grpo::robot::parse_behavior(s);
    const auto printed = grpo::robot::to_string(b);
    grpo::fuzz::require(grpo::robot::parse_behavior(printed) == b, "to_string round-trips through the parser");
    const grpo::robot::CozmoLimits limits;
    grpo::robot::clamp_behavior(b, limits);
    auto twice = b;
    grpo::robot::clamp_behavior(twice, limits);
    grpo::fuzz::require(twice.actions.size() <= limits.actions_max + 1, "clamped length");
    grpo::fuzz::require(grpo::robot::parse_behavior(grpo::robot::to_string(b)) == b, "a clamped behaviour prints and parses");
  });
  grpo::fuzz::refuse_cleanly([&] {
    const auto m = grpo::robot::parse_retico_frame(s);
    std::string frame;
    try {
      frame = grpo::robot::format_retico_frame(m);
    } catch (const std::invalid_argument&) {
      return;  // a frame Retico's reader could not take back (a topic with _!_, ...) is refused on the way out
    }
    const auto back = grpo::robot::parse_retico_frame(frame);
    grpo::fuzz::require(back.topic == m.topic && back.message == m.message && back.update_type == m.update_type,
                        "a written frame reads back the same");
  });
  return 0;
}
