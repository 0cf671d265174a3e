#pragma once
// --answer-durability, the one definition shared by grpo online, grpo serve and grpo-robot.

#include <grpo/online/emotion_manager.hpp>

#include "choice_option.hpp"

namespace grpo {

inline void add_answer_durability_option(CLI::App* cmd, online::OnlineOptions& o) {
  add_choice_option(cmd, "--answer-durability", o.answer_durability, online::answer_durability_names(), online::parse_answer_durability,
                    online::answer_durability_name,
                    "When an answer is acknowledged: disk (after its log record is synced: survives a power cut) "
                    "or os (once the kernel has it: survives a killed process)");
}

}  // namespace grpo
