#pragma once
/// \file
/// Where the robot's spoken reply comes from (torch-free): the paper used ChildLM, a toddler-like
/// language model; here a responder is pluggable. Built in: a toddler-style responder (short
/// replies, at most ten words) and an external command (ChildLM or anything else behind a pipe).
///
/// Example:
///
///     grpo::robot::ToddlerResponder toddler(/*seed=*/1);
///     std::string reply = toddler.reply("Should we draw a circle?");  // "Circle! Yes! Me draw!"
///     grpo::robot::CommandResponder childlm({"/usr/local/bin/childlm-reply"});
///     reply = childlm.reply("Look, a rainbow!");  // the command's first output line

#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace grpo::robot {

class Responder {
 public:
  virtual ~Responder() = default;
  /// The robot's reply to what the human said (never empty). Throws std::runtime_error when the
  /// reply cannot be made (a command that fails).
  virtual std::string reply(const std::string& human) = 0;
};

/// Short, toddler-like replies from the words of the utterance: a repeated noun, a question back,
/// comfort for sad words, excitement for play; at most `max_words` words. Deterministic per seed.
class ToddlerResponder : public Responder {
 public:
  explicit ToddlerResponder(std::uint64_t seed = 1, std::size_t max_words = 10);
  std::string reply(const std::string& human) override;

 private:
  std::mt19937_64 rng_;
  std::size_t max_words_;
};

/// Runs `argv` once per reply with the human utterance on its standard input (one line) and uses
/// the first line it prints (trimmed, cut to `max_words` words). Throws std::runtime_error naming
/// the command when it cannot start, exits non-zero, prints nothing or takes longer than
/// `timeout_ms`.
class CommandResponder : public Responder {
 public:
  explicit CommandResponder(std::vector<std::string> argv, int timeout_ms = 10000, std::size_t max_words = 10);
  std::string reply(const std::string& human) override;

 private:
  std::vector<std::string> argv_;
  int timeout_ms_;
  std::size_t max_words_;
};

/// The first `max_words` whitespace-separated words of `text`, single-spaced.
std::string first_words(const std::string& text, std::size_t max_words);

}  // namespace grpo::robot
