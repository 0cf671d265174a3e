#include "grpo/robot/spoken_feedback.hpp"

#include <array>
#include <cctype>
#include <vector>

namespace grpo::robot {
namespace {

constexpr std::array<std::string_view, 24> kYes = {
    "yes", "yeah", "yep", "yup", "yes it was", "right", "thats right", "that was right", "that is right",
    "correct", "thats correct", "that was correct", "exactly", "good", "good job", "well done", "yes good",
    "that fits", "it fits", "yes that was right", "yes thats right", "perfect", "spot on", "you got it"};
constexpr std::array<std::string_view, 20> kNo = {
    "no", "nope", "nah", "no it wasnt", "wrong", "thats wrong", "that was wrong", "that is wrong",
    "not right", "thats not right", "that was not right", "that wasnt right", "incorrect", "no thats wrong",
    "no that was wrong", "not really", "it doesnt fit", "that doesnt fit", "no wrong", "not at all"};
constexpr std::array<std::string_view, 4> kOpeners = {"oh ", "um ", "uh ", "well "};
constexpr std::array<std::string_view, 2> kClosers = {" robot", " cozmo"};

template <std::size_t N>
bool listed(const std::array<std::string_view, N>& list, std::string_view s) {
  for (auto p : list)
    if (p == s) return true;
  return false;
}

}  // namespace

std::string normalize_utterance(std::string_view u) {
  std::string out;
  bool space = false;
  for (char c : u) {
    const auto uc = static_cast<unsigned char>(c);
    if (std::isalnum(uc) && uc < 0x80) {
      if (space && !out.empty()) out += ' ';
      space = false;
      out += static_cast<char>(std::tolower(uc));
    } else if (c == '\'') {
      // "that's" -> "thats": an apostrophe joins its word
    } else {
      space = true;
    }
  }
  return out;
}

std::optional<bool> spoken_feedback(std::string_view utterance) {
  const std::string s = normalize_utterance(utterance);
  // The phrase itself, or after an opener and/or before a closer ("well done" is a phrase, "well,
  // yes" an opener and a phrase).
  std::vector<std::string> forms = {s};
  for (auto o : kOpeners)
    if (s.size() > o.size() && s.compare(0, o.size(), o) == 0) forms.push_back(s.substr(o.size()));
  for (std::size_t i = 0, n = forms.size(); i < n; ++i)
    for (auto c : kClosers)
      if (forms[i].size() > c.size() && forms[i].compare(forms[i].size() - c.size(), c.size(), c) == 0)
        forms.push_back(forms[i].substr(0, forms[i].size() - c.size()));
  for (const auto& f : forms) {
    if (listed(kYes, f)) return true;
    if (listed(kNo, f)) return false;
  }
  return std::nullopt;
}

}  // namespace grpo::robot
