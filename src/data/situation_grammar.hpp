#pragma once
// The second grammar of the synthetic generator (private to src/data): everyday situations told in
// a school-age child's words, answered by the robot as a companion would ("That's so unfair!"),
// where the first grammar's child speaks in neutral templates and its robot in toddler talk.
//
// A situation is a template tagged, like the first grammar's phrases, with the emotions it may
// express (grpo/data/synth_grammar.hpp's bits) and with a topic of its own. Template slots are
// looked up in the lexicon (situation_lexicon()) and drawn once per utterance: "{person}" ->
// "my brother", "{Person}" -> "My brother"; "{!}" is the emotion's end punctuation.

#include "data/synth_grammar.hpp"

#include <cstdint>
#include <vector>

namespace grpo::data::synth_detail {

struct Situation {
  const char* text;
  std::uint8_t emotions;
  const char* topic;
};

struct LexiconEntry {
  const char* slot;                // "person"
  std::vector<const char*> words;  // "my brother", "my friend Sam", ...
};

const std::vector<Situation>& situations();
const std::vector<LexiconEntry>& situation_lexicon();
// Companion replies: openers, cores and closers.
const RobotGrammar& companion_grammar();

}  // namespace grpo::data::synth_detail
