#pragma once
/// \file
/// The synthetic human-robot dialogue set of the paper's Experiment 1, generated from hand-written
/// grammars instead of an LLM, and its SFT / GRPO / test splits.
///
/// Each interaction is drawn from three variables, as the paper's NeMo Data Designer prompt did:
/// a target emotion (one of the six clusters), a conversation topic (synth_topics()) and an
/// interaction style (synth_styles()). Every topic x style x emotion cell is used once per pass
/// over the cells, in a shuffled order, so a set of at least 14 x 6 x 6 = 504 records holds every
/// cell and the classes are balanced. Utterances are at most ten words; the robot talks like a
/// toddler ("Together? Yes! Let's color them!"). No two records share both utterances.
///
/// The output is a deterministic function of SynthOptions: the generator uses its own PRNG
/// (splitmix64 seeding xoshiro256**), not the standard distributions, whose output differs
/// between standard libraries. docs/data.md describes the grammar.
///
/// A written data set is a directory:
///
///     sft.jsonl       10% of the records (stratified by emotion): supervised fine-tuning
///     grpo.jsonl      81%: offline GRPO training
///     test.jsonl       9%: held out from the GRPO part for evaluation
///     manifest.json   {"format": "grpo-synthetic-dialogues", "version": 1, "options": {...},
///                      "labels": [...], "topics": [...], "styles": [...], "total": N,
///                      "splits": {"sft": {"count": n, "per_class": {"anger_frustration": k, ...}}, ...},
///                      "label_noise": {"rate": p, "relabeled": m, "relabeled_ids": [...]}}
///
/// The JSONL records are those of grpo/data/dialogue.hpp.

#include "grpo/data/dialogue.hpp"
#include "grpo/data/labels.hpp"

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace grpo::data {

/// What to generate.
///
/// Example:
///
///     grpo::data::SynthOptions options;  // 10,000 interactions, seed 1, no label noise
///     options.seed = 7;
///     options.label_noise = 0.1;
struct SynthOptions {
  std::size_t count = 10000;       ///< number of unique interactions
  std::uint64_t seed = 1;          ///< same seed and options, same records, byte for byte
  double label_noise = 0.0;        ///< fraction in [0, 1) relabelled to a uniformly drawn other class
  double specific_cue_rate = 0.4;  ///< chance that an emotional phrase is specific to its class rather
                                   ///< than shared with a similar one; higher makes the set easier
  /// Share of human utterances rewritten by one or two paraphrases (word order, question forms,
  /// politeness, contractions, fillers, punctuation, lower case, a typo: grpo/data/paraphrase.hpp;
  /// within each grammar's word limit), drawn from a stream of their own
  /// (0, the default, gives the set byte for byte as without it).
  double paraphrase_rate = 0.0;
  /// Share of the interactions drawn from the situation grammar instead: everyday things that
  /// happen to a school-age child (friends, school, family, play, food, pets, body, weather) told
  /// in its words, up to 16 of them, and answered by the robot as a companion ("That's so
  /// unfair!") rather than in toddler talk; style "situation", topics of their own. Drawn from a
  /// stream of their own after the first grammar's records (0, the default, gives the set byte for
  /// byte as without it). docs/data.md describes both grammars.
  double situation_rate = 0.0;
};

/// A generated set: the records and, for each, the emotion its text was written for.
///
/// Example:
///
///     grpo::data::SynthOptions options;
///     options.count = 1000;
///     options.label_noise = 0.1;
///     const auto set = grpo::data::generate_synthetic(options);
///     set.records.size();   // 1000
///     set.relabeled();      // 100: records whose emotion differs from intended
struct SyntheticSet {
  std::vector<DialogueRecord> records;  ///< emotion is the label after noise
  std::vector<int> intended;            ///< the emotion each record's text expresses
  /// How many records label noise relabelled (records[i].emotion != intended[i]).
  std::size_t relabeled() const;
};

/// Generates the set; throws std::invalid_argument for a bad option (count 0, noise outside
/// [0, 1), rate outside [0, 1]) and std::runtime_error when `count` unique interactions cannot
/// be found.
SyntheticSet generate_synthetic(const SynthOptions& options = {});

/// The topics and styles the generator draws from (14 and 6).
const std::vector<std::string>& synth_topics();
const std::vector<std::string>& synth_styles();

/// Split fractions; what is left after sft and test is the GRPO training split.
///
/// Example:
///
///     grpo::data::SplitOptions half{/*sft_fraction=*/0.5, /*test_fraction=*/0.1};  // grpo gets 40%
struct SplitOptions {
  double sft_fraction = 0.10;   ///< the paper's 10% SFT subset
  double test_fraction = 0.09;  ///< held out from the 90% GRPO part (about 900 of 10,000)
};

/// The three splits of a data set, each in the records' original order.
///
/// Example:
///
///     const auto splits = grpo::data::split_dataset(set.records, /*seed=*/1);
///     // 10,000 records: splits.sft.size() == 1000, splits.grpo.size() == 8100, splits.test.size() == 900
struct DatasetSplits {
  std::vector<DialogueRecord> sft;
  std::vector<DialogueRecord> grpo;
  std::vector<DialogueRecord> test;
};

/// Splits stratified by emotion, deterministically from `seed`: round(fraction x N) records go to
/// each of sft and test, shared between the classes in proportion to their sizes (largest
/// remainder), each class's records drawn by a seeded shuffle. Throws std::invalid_argument for
/// fractions outside [0, 1] or summing to more than 1.
DatasetSplits split_dataset(const std::vector<DialogueRecord>& records, std::uint64_t seed,
                            const SplitOptions& options = {});

/// A small text table: records per split and class.
std::string describe_splits(const DatasetSplits& splits, const LabelSet& labels);

/// The result of write_synthetic_dataset().
///
/// Example:
///
///     const auto written = grpo::data::write_synthetic_dataset("datasets/synthetic");
///     std::cout << grpo::data::describe_splits(written.splits, grpo::data::LabelSet::paper_default());
struct WrittenDataset {
  SyntheticSet set;      ///< every generated record
  DatasetSplits splits;  ///< as written to sft.jsonl, grpo.jsonl, test.jsonl
  std::string manifest;  ///< the manifest.json text
};

/// Generates a set, splits it (seed = options.seed) and writes sft.jsonl, grpo.jsonl, test.jsonl
/// and manifest.json into `dir` (created if needed; files replaced atomically).
WrittenDataset write_synthetic_dataset(const std::string& dir, const SynthOptions& options = {});

}  // namespace grpo::data
