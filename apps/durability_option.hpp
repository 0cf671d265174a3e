#pragma once
// --answer-durability, the one definition shared by grpo online, grpo serve and grpo-robot.

#include <grpo/online/emotion_manager.hpp>

#include <CLI/CLI.hpp>

#include <map>
#include <string>

namespace grpo {

inline void add_answer_durability_option(CLI::App* cmd, online::OnlineOptions& o) {
  const std::map<std::string, online::AnswerDurability> names{{"disk", online::AnswerDurability::kDisk},
                                                               {"os", online::AnswerDurability::kOs}};
  cmd->add_option("--answer-durability", o.answer_durability,
                  "When an answer is acknowledged: disk (after its log record is synced: survives a power cut) "
                  "or os (once the kernel has it: survives a killed process)")
      ->transform(CLI::CheckedTransformer(names))
      ->default_str("disk");
}

}  // namespace grpo
