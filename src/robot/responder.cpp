#include "grpo/robot/responder.hpp"

#include "grpo/robot/command.hpp"

#include "detail/text_util.hpp"

#include <array>
#include <cctype>
#include <set>
#include <sstream>
#include <stdexcept>

namespace grpo::robot {
namespace {

using grpo::detail::capitalized;

const std::set<std::string> kStop = {
    "the", "and", "you", "your", "are", "can", "what", "this", "that", "with", "have", "for", "was", "were", "will",
    "our", "its", "it's", "not", "but", "all", "too", "now", "then", "there", "here", "they", "them", "she", "his",
    "her", "him", "who", "why", "how", "did", "does", "let's", "lets", "shall", "should", "would", "could", "we",
    "me", "my", "mine", "yes", "no", "okay", "ok", "look", "see", "like", "want", "some", "just", "very", "really",
    "about", "into", "from", "over", "again", "today", "please", "robot", "cozmo", "hello", "hi", "hey"};
const std::set<std::string> kSad = {"sad", "lost", "hurt", "cry", "crying", "broke", "broken", "sick", "scared", "alone",
                                    "miss", "angry", "mad", "fell", "ouch", "tired", "bored"};
const std::set<std::string> kPlay = {"play", "game", "ball", "draw", "color", "colour", "paint", "build", "blocks",
                                     "dance", "sing", "run", "jump", "together", "fun", "toy", "toys"};

std::string fill(const std::string& pattern, const std::string& noun) {
  std::string out;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    if (pattern.compare(i, 3, "{N}") == 0) {
      out += noun;
      i += 2;
    } else {
      out += pattern[i];
    }
  }
  return out;
}

}  // namespace

std::string first_words(const std::string& text, std::size_t max_words) {
  std::istringstream in(text);
  std::string out, w;
  for (std::size_t n = 0; n < max_words && in >> w; ++n) out += (out.empty() ? "" : " ") + w;
  return out;
}

ToddlerResponder::ToddlerResponder(std::uint64_t seed, std::size_t max_words) : rng_(seed), max_words_(max_words) {
  if (max_words < 2) throw std::invalid_argument("a toddler reply needs at least 2 words");
}

namespace {

// Typographic punctuation as ASCII: the right single quote as an apostrophe ("it’s"), the other
// marks of Unicode's General Punctuation block (U+2000..U+207F: spaces, dashes, quotes, the
// ellipsis) and the no-break space as word breaks, so that only letters join words.
std::string plain_punctuation(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const auto b0 = static_cast<unsigned char>(s[i]);
    const auto b1 = i + 1 < s.size() ? static_cast<unsigned char>(s[i + 1]) : 0;
    const auto b2 = i + 2 < s.size() ? static_cast<unsigned char>(s[i + 2]) : 0;
    if (b0 == 0xE2 && (b1 == 0x80 || b1 == 0x81) && b2 >= 0x80 && b2 <= 0xBF) {
      out += b1 == 0x80 && b2 == 0x99 ? '\'' : ' ';
      i += 2;
    } else if (b0 == 0xC2 && b1 == 0xA0) {
      out += ' ';
      i += 1;
    } else {
      out += s[i];
    }
  }
  return out;
}

// Characters (UTF-8 code points) of a word, not bytes.
std::size_t letters(const std::string& w) {
  std::size_t n = 0;
  for (char c : w) n += (static_cast<unsigned char>(c) & 0xC0) != 0x80 ? 1 : 0;
  return n;
}

}  // namespace

std::string ToddlerResponder::reply(const std::string& human_text) {
  const std::string human = plain_punctuation(human_text);
  std::vector<std::string> words;
  std::string w;
  for (char c : human) {
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x80) {  // a byte of a UTF-8 letter ("café", "crème"): kept as it is
      w += c;
    } else if (std::isalpha(u) || c == '\'') {
      w += static_cast<char>(std::tolower(u));
    } else if (!w.empty()) {
      words.push_back(w);
      w.clear();
    }
  }
  if (!w.empty()) words.push_back(w);
  bool sad = false, play = false;
  std::string noun;
  for (const auto& x : words) {
    sad = sad || kSad.count(x) > 0;
    play = play || kPlay.count(x) > 0;
    if (letters(x) >= 3 && !kStop.count(x) && !kSad.count(x)) noun = x;  // the last content word
  }
  const bool question = human.find('?') != std::string::npos;
  std::vector<std::string> choices;
  if (sad) choices = {"Oh no... Hug?", "Sad? Me help!", "Oh no. Poor you.", "Aww. Me sad too."};
  else if (noun.empty()) choices = {"Yes!", "Ooh!", "Okay! Okay!", "Hi! Me here!"};
  else if (play) choices = {"{N}! Yes! Let's play!", "Together? Yes! {N}!", "Me too! {N}!", "{N}! Me first!"};
  else if (question) choices = {"{N}? Yes! Yes!", "{N}? Me want!", "Hmm... {N}? Okay!", "{N}? Me think yes!"};
  else choices = {"{N}! Wow!", "Ooh, {N}!", "{N}? Me like!", "Yay! {N}!"};
  const auto& pick = choices[std::uniform_int_distribution<std::size_t>(0, choices.size() - 1)(rng_)];
  return first_words(fill(pick, capitalized(noun)), max_words_);
}

CommandResponder::CommandResponder(std::vector<std::string> argv, int timeout_ms, std::size_t max_words)
    : argv_(std::move(argv)), timeout_ms_(timeout_ms), max_words_(max_words) {
  if (argv_.empty()) throw std::invalid_argument("a command responder needs a command");
}

std::string CommandResponder::reply(const std::string& human) {
  CommandOptions o;
  o.timeout_ms = timeout_ms_;
  o.what = "reply command";
  const auto reply = first_words(run_command(argv_, human, o), max_words_);
  if (reply.empty()) throw std::runtime_error("reply command '" + argv_.front() + "': printed no reply");
  return reply;
}

}  // namespace grpo::robot
