#pragma once
/// \file
/// Spoken-style answers in the text input: "yes", "that was right", "no", "wrong" are an answer
/// about the emotion the robot just showed, not a new dialogue turn (torch-free).
///
/// The whole utterance must be an answer: it is lowercased, stripped of punctuation and extra
/// spaces, and compared with a fixed list of phrases (optionally after "oh", "um" or "well" and
/// before "robot" or "cozmo"), so that "no, I want the red one" stays a turn.
///
/// Example:
///
///     grpo::robot::spoken_feedback("Yes!");              // true
///     grpo::robot::spoken_feedback("that was wrong");    // false
///     grpo::robot::spoken_feedback("no I want the red one");  // std::nullopt: a turn

#include <optional>
#include <string>
#include <string_view>

namespace grpo::robot {

/// true for an approving answer, false for a disapproving one, std::nullopt for anything else.
std::optional<bool> spoken_feedback(std::string_view utterance);

/// The normalised form compared: lowercase ASCII letters, digits and single spaces ("That's
/// RIGHT!" -> "thats right").
std::string normalize_utterance(std::string_view utterance);

}  // namespace grpo::robot
