#pragma once
/// \file
/// A behaviour library per emotion (datasets/behaviors/cozmo.jsonl) and the synthesis of a new
/// behaviour per turn from it, with a novelty rule so that the robot does not repeat itself
/// (torch-free).
///
/// The library file is JSONL, one `{"emotion": LABEL, "behavior": TEXT}` per line (LABEL in any
/// spelling grpo::data::LabelSet accepts, TEXT in GRED's grammar, grpo/robot/behavior.hpp).
///
/// A synthesised behaviour recombines segments of the emotion's library behaviours: a face, an
/// utterance and one or two movement runs (consecutive turns, drives, head and lift moves, kept
/// whole so that a wiggle stays a wiggle), each drawn from a different library behaviour where
/// the library allows, in one of a few orders. A candidate is new when its action tokens overlap
/// those of each of the emotion's last `history` behaviours by at most `max_overlap` (Jaccard over
/// the sets of action tokens); after `attempts` candidates the least overlapping one is used.
///
/// Example:
///
///     auto library = grpo::robot::BehaviorLibrary::load("datasets/behaviors/cozmo.jsonl", labels);
///     grpo::robot::BehaviorSynthesizer synth(library, grpo::robot::SynthesisOptions().seed(7));
///     grpo::robot::Behavior b = synth.next(labels.index_of("joy_hope"));

#include "grpo/robot/behavior.hpp"

#include <cstdint>
#include <deque>
#include <memory>
#include <random>
#include <string>
#include <vector>

namespace grpo::data {
class LabelSet;
}

namespace grpo::robot {

class BehaviorLibrary {
 public:
  /// Reads a library file; throws std::runtime_error naming the file and line for a malformed line,
  /// an unknown label or a behaviour outside the grammar, and for an emotion with no behaviour.
  static BehaviorLibrary load(const std::string& path, const data::LabelSet& labels);
  /// A library from behaviours already parsed, one list per class index (none may be empty).
  explicit BehaviorLibrary(std::vector<std::vector<Behavior>> per_emotion);

  std::size_t num_emotions() const { return per_emotion_.size(); }
  /// The behaviours of class `emotion`; throws std::out_of_range.
  const std::vector<Behavior>& behaviors(std::size_t emotion) const;

 private:
  std::vector<std::vector<Behavior>> per_emotion_;
};

/// Settings of BehaviorSynthesizer. `SynthesisOptions().history(8).max_overlap(0.5).seed(3)`.
struct SynthesisOptions {
  SynthesisOptions& history(std::size_t v) { history_ = v; return *this; }
  SynthesisOptions& max_overlap(double v) { max_overlap_ = v; return *this; }
  SynthesisOptions& attempts(int v) { attempts_ = v; return *this; }
  SynthesisOptions& limits(const CozmoLimits& v) { limits_ = v; return *this; }
  SynthesisOptions& seed(std::uint64_t v) { seed_ = v; return *this; }

  std::size_t history_ = 8;  ///< behaviours remembered per emotion by the novelty rule
  double max_overlap_ = 0.5; ///< largest Jaccard overlap of action tokens with a remembered one
  int attempts_ = 32;        ///< candidates tried before the least overlapping is taken
  CozmoLimits limits_;       ///< every result is clamped to these (and turns back to the person)
  std::uint64_t seed_ = 1;   ///< the same seed gives the same sequence of behaviours
};

/// Jaccard overlap of the two behaviours' sets of action tokens (to_string of each action), 0..1.
double action_overlap(const Behavior& a, const Behavior& b);

class BehaviorSynthesizer {
 public:
  /// Keeps a reference to `library`, which must outlive the synthesizer. Throws
  /// std::invalid_argument for attempts < 1 or max_overlap outside [0, 1].
  BehaviorSynthesizer(const BehaviorLibrary& library, SynthesisOptions options = SynthesisOptions());

  /// A new behaviour for class `emotion` (clamped), remembered for the novelty rule. Throws
  /// std::out_of_range for an emotion the library does not have.
  Behavior next(std::size_t emotion);
  /// The largest overlap of the last behaviour next() returned with the ones remembered before it.
  double last_overlap() const { return last_overlap_; }

 private:
  Behavior candidate(std::size_t emotion);
  const BehaviorLibrary& library_;
  SynthesisOptions options_;
  std::mt19937_64 rng_;
  std::vector<std::deque<Behavior>> recent_;
  double last_overlap_ = 0;
};

}  // namespace grpo::robot
