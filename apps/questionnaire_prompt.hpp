#pragma once
// Asks a questionnaire on the terminal (grpo study after each session, grpo online --questionnaire).

#include <grpo/study/questionnaire.hpp>

#include <nlohmann/json.hpp>

#include <cstdio>
#include <functional>
#include <stdexcept>
#include <string>

namespace grpo::apps {

/// Asks every item on stderr, reading answers with `read_line` (false: input ended); invalid answers
/// are asked again, Enter skips an item. Returns the answers by item id.
inline nlohmann::json ask_questionnaire(const study::Questionnaire& q, const std::function<bool(std::string&)>& read_line) {
  nlohmann::json answers = nlohmann::json::object();
  std::fprintf(stderr, "\nPlease answer a few questions about the robot (Enter skips one).\n");
  for (const auto& item : q.items()) {
    for (;;) {
      std::fprintf(stderr, "%s %s ", item.text.c_str(), study::answer_hint(item).c_str());
      std::fflush(stderr);
      std::string line;
      if (!read_line(line)) return answers;
      try {
        const auto a = study::parse_answer(item, line);
        if (a) answers[item.id] = *a;
        break;
      } catch (const std::invalid_argument& e) {
        std::fprintf(stderr, "  %s\n", e.what());
      }
    }
  }
  return answers;
}

}  // namespace grpo::apps
