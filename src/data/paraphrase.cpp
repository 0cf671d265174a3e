#include "grpo/data/paraphrase.hpp"

#include "data/random.hpp"
#include "detail/text_util.hpp"

#include <algorithm>
#include <cctype>
#include <iterator>
#include <stdexcept>
#include <utility>

namespace grpo::data {
namespace {

bool is_letter(char c) { return std::isalpha(static_cast<unsigned char>(c)) != 0; }

// Replaces whole-word occurrences of `from` (the first letter in either case) with `to`, keeping the case of the first letter.
std::string replace_words(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t pos = 0; pos + from.size() <= s.size();) {
    const bool first_matches = std::tolower(static_cast<unsigned char>(s[pos])) == from[0];
    if (first_matches && s.compare(pos + 1, from.size() - 1, from, 1, std::string::npos) == 0 &&
        (pos == 0 || !is_letter(s[pos - 1])) && (pos + from.size() == s.size() || !is_letter(s[pos + from.size()]))) {
      std::string repl = to;
      if (std::isupper(static_cast<unsigned char>(s[pos]))) repl[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(repl[0])));
      s.replace(pos, from.size(), repl);
      pos += repl.size();
    } else {
      ++pos;
    }
  }
  return s;
}

std::string contract(std::string s) {
  static const std::pair<const char*, const char*> pairs[] = {
      {"i am", "I'm"},        {"do not", "don't"},   {"does not", "doesn't"}, {"did not", "didn't"},
      {"is not", "isn't"},    {"are not", "aren't"}, {"can not", "can't"},    {"cannot", "can't"},
      {"will not", "won't"},  {"it is", "it's"},     {"that is", "that's"},   {"you are", "you're"},
      {"we are", "we're"},    {"they are", "they're"}, {"let us", "let's"},   {"i will", "I'll"},
      {"going to", "gonna"},  {"want to", "wanna"},  {"have to", "hafta"}};
  for (const auto& [from, to] : pairs) s = replace_words(std::move(s), from, to);
  return s;
}

// The first letter in lower case when it starts a capitalised word ("Mommy" -> "mommy"); "I",
// "I'm" and words in capitals ("NO") keep theirs.
std::string decapitalized(std::string s) {
  if (s.size() > 1 && std::isupper(static_cast<unsigned char>(s[0])) && std::islower(static_cast<unsigned char>(s[1])))
    s[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(s[0])));
  return s;
}

std::string filler(std::string s, detail::Rng& rng) {
  static const char* fillers[] = {"um, ", "so ", "hey robot, ", "oh ", "you know what? ", "and ", "look, "};
  return fillers[rng.below(std::size(fillers))] + decapitalized(std::move(s));
}

std::string vary_punctuation(std::string s, detail::Rng& rng) {
  if (s.empty()) return s;
  const char last = s.back();
  if (last == '!' || last == '?') return s + std::string(1 + rng.below(2), last);
  if (last == '.') s.pop_back();
  return s;
}

std::string typo(std::string s, detail::Rng& rng) {
  std::vector<std::pair<std::size_t, std::size_t>> words;  // [begin, end) of words of >= 4 letters
  for (std::size_t i = 0; i < s.size();) {
    if (!is_letter(s[i])) { ++i; continue; }
    std::size_t j = i;
    while (j < s.size() && is_letter(s[j])) ++j;
    if (j - i >= 4) words.emplace_back(i, j);
    i = j;
  }
  if (words.empty()) return s;
  const auto [b, e] = words[rng.below(words.size())];
  const std::size_t at = b + 1 + rng.below(e - b - 2);  // an interior letter with a right neighbour
  const char here = s[at], next = s[at + 1];
  switch (rng.below(3)) {
    case 0:
      if (here != next) {  // swapping "pp" would change nothing: drop a letter instead
        std::swap(s[at], s[at + 1]);
        break;
      }
      [[fallthrough]];
    case 1: s.erase(at, 1); break;
    default: s.insert(at, 1, here); break;
  }
  return s;
}

// The final punctuation run ("!!", "?", "") and what comes before it.
std::pair<std::string, std::string> split_end(const std::string& s) {
  std::size_t end = s.size();
  while (end > 0 && (s[end - 1] == '!' || s[end - 1] == '?' || s[end - 1] == '.')) --end;
  return {s.substr(0, end), s.substr(end)};
}

// Word order: two clauses around the first ", " swap places ("It's not fair, he gets more" ->
// "He gets more, it's not fair"), or a final time phrase moves to the front ("I saw a frog
// today" -> "Today I saw a frog"). Nothing else is reordered.
std::string reorder(std::string s) {
  auto [body, end] = split_end(s);
  const auto comma = body.find(", ");
  if (comma != std::string::npos && comma > 0 && comma + 2 < body.size()) {
    const std::string first = body.substr(0, comma), second = body.substr(comma + 2);
    return grpo::detail::capitalized(second) + ", " + decapitalized(first) + end;
  }
  static const char* times[] = {" today", " tomorrow", " yesterday", " this morning", " last night",
                                " next week", " last week", " this weekend", " at recess", " after school"};
  for (const char* t : times) {
    const std::string phrase(t);
    if (body.size() > phrase.size() + 2 && body.compare(body.size() - phrase.size(), phrase.size(), phrase) == 0) {
      const std::string rest = body.substr(0, body.size() - phrase.size());
      return grpo::detail::capitalized(phrase.substr(1)) + " " + decapitalized(rest) + end;
    }
  }
  return s;
}

// A statement asks for agreement ("We won!" -> "We won, you know?"); a question is asked
// round the houses ("How far is the moon?" -> "I wonder, how far is the moon?").
std::string question_form(std::string s, detail::Rng& rng) {
  auto [body, end] = split_end(s);
  if (body.empty()) return s;
  if (end.find('?') != std::string::npos) {
    static const char* openers[] = {"I wonder, ", "can I ask you something? ", "do you know "};
    return openers[rng.below(std::size(openers))] + decapitalized(body) + "?";
  }
  static const char* tags[] = {", right?", ", you know?", ", did you know?", ", okay?"};
  return body + tags[rng.below(std::size(tags))];
}

// Politeness: a request gets "please" ("Can we go?" -> "Can we please go?", "Could you ..."),
// anything else a polite opener ("Excuse me, ...", "Robot, ...").
std::string polite(std::string s, detail::Rng& rng) {
  for (const char* request : {"Can we ", "Can you ", "Can I ", "Will you ", "Could you "}) {
    const std::string r(request);
    if (s.compare(0, r.size(), r) == 0) {
      std::string out = s.insert(r.size(), "please ");
      if (r == "Can you " && rng.chance(0.5)) out.replace(0, 3, "Could");
      return out;
    }
  }
  static const char* openers[] = {"Excuse me, ", "Robot, ", "Um, excuse me, "};
  return openers[rng.below(std::size(openers))] + decapitalized(s);
}

}  // namespace

const std::vector<std::string>& paraphrase_operators() {
  static const std::vector<std::string> names = {"order", "question", "polite", "contract", "filler",
                                                 "punctuation", "lower", "typo"};
  return names;
}

std::string apply_paraphrases(std::string_view text, const std::vector<std::string>& operators, std::uint64_t seed) {
  const auto& names = paraphrase_operators();
  for (const auto& op : operators)
    if (std::find(names.begin(), names.end(), op) == names.end())
      throw std::invalid_argument("unknown paraphrase operator '" + op +
                                  "' (order, question, polite, contract, filler, punctuation, lower, typo)");
  detail::Rng rng(seed);
  std::string s(text);
  const auto wanted = [&](const char* name) { return std::find(operators.begin(), operators.end(), name) != operators.end(); };
  if (wanted("order")) s = reorder(std::move(s));
  if (wanted("question")) s = question_form(std::move(s), rng);
  if (wanted("polite")) s = polite(std::move(s), rng);
  if (wanted("contract")) s = contract(std::move(s));
  if (wanted("filler")) s = filler(std::move(s), rng);
  if (wanted("punctuation")) s = vary_punctuation(std::move(s), rng);
  if (wanted("lower")) s = grpo::detail::lower(s);
  if (wanted("typo")) s = typo(std::move(s), rng);
  return s;
}

std::string paraphrase_utterance(std::string_view text, std::uint64_t seed) {
  detail::Rng rng(seed ^ 0x7061726170ull);  // "parap": the draw of operators, apart from their own
  const auto& names = paraphrase_operators();
  std::vector<std::string> chosen;
  const std::size_t count = 1 + rng.below(2);
  while (chosen.size() < count) {
    const auto& op = names[rng.below(names.size())];
    if (std::find(chosen.begin(), chosen.end(), op) == chosen.end()) chosen.push_back(op);
  }
  return apply_paraphrases(text, chosen, seed);
}

}  // namespace grpo::data
