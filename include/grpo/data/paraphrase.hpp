#pragma once
/// \file
/// Surface paraphrases of a child's utterance, the way natural speech departs from the synthetic
/// grammar's clean sentences (torch-free). Each operator keeps the meaning:
///
///   order        two clauses around the first ", " swap, or a final time phrase moves to the front
///                ("I saw a frog today" -> "Today I saw a frog")
///   question     a statement asks for agreement ("We won, right?"), a question is asked round the
///                houses ("I wonder, how far is the moon?")
///   polite       "please" in a request ("Can we please go?", "Could you please ..."), else a polite
///                opener ("Excuse me, ...")
///   contract     "I am" -> "I'm", "do not" -> "don't", "going to" -> "gonna", ... (whole words)
///   filler       "um, ", "so ", "hey robot, ", "oh ", "you know what? " in front
///   punctuation  the final "!" or "?" doubled or tripled, or a final "." dropped
///   lower        the whole utterance in lower case
///   typo         one word of four letters or more with two letters swapped, one dropped or one doubled
///
/// Example:
///
///     grpo::data::paraphrase_utterance("I am so happy!", 7);  // e.g. "um, I'm so happy!!"

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace grpo::data {

/// The operator names, in the order they are applied.
const std::vector<std::string>& paraphrase_operators();

/// `text` with the named operators applied in paraphrase_operators() order; randomness (which filler,
/// which word gets the typo) from `seed`. Throws std::invalid_argument for an unknown operator.
std::string apply_paraphrases(std::string_view text, const std::vector<std::string>& operators, std::uint64_t seed);

/// One or two operators drawn from `seed`, applied: what SynthOptions::paraphrase_rate does to a
/// human utterance. Returns `text` unchanged when no operator changes it.
std::string paraphrase_utterance(std::string_view text, std::uint64_t seed);

}  // namespace grpo::data
