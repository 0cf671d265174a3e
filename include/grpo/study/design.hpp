#pragma once
/// \file
/// Counterbalancing for a within-subjects study (the paper's Experiment 3: every participant meets
/// every condition, e.g. the Baseline and the GRPO emotion manager, in an order that balances
/// position and carry-over effects). Torch-free, pure functions.
///
/// A Williams design is a Latin square (each condition once in every row and at every position)
/// that is also balanced for first-order carry-over: every ordered pair (a, b) of different
/// conditions appears as neighbours (a right before b) equally often over its rows. For an even
/// number of conditions n one square of n rows does it (each ordered pair exactly once); for an odd
/// n it takes the square and its mirror (each row reversed), 2n rows, each pair twice.
/// Construction: the first row is 0, 1, n-1, 2, n-2, 3, ...; row i adds i to every entry (mod n);
/// for odd n rows n..2n-1 are rows 0..n-1 reversed.
///
///     williams_design(2)  -> {{0, 1}, {1, 0}}
///     williams_design(3)  -> {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}, {0, 2, 1}, {1, 0, 2}}
///     williams_design(4)  -> {{0, 1, 3, 2}, {1, 2, 0, 3}, {2, 3, 1, 0}, {3, 0, 2, 1}}
///
/// Participants get the rows (sequences) in turn: participant i (0-based, in the given order)
/// gets sequence i mod rows. The design is balanced only when the number of participants is a
/// multiple of the number of sequences; otherwise DesignPlan::imbalance says how it is off.
///
/// Example:
///
///     const auto plan = grpo::study::assign_orders({"P01", "P02", "P03", "P04"}, 2);
///     plan.assignments[1].order;      // {1, 0}: P02 meets condition 1 first
///     plan.balanced;                  // true (4 participants over 2 sequences)
///     grpo::study::blind_label(0);    // "robot A": what P02 is told about its first session

#include <cstddef>
#include <string>
#include <vector>

namespace grpo::study {

/// The Williams design for `conditions` conditions (0..n-1): n rows for even n, 2n rows (the square,
/// then its mirror) for odd n; every row is an order of all conditions. Throws std::invalid_argument
/// when `conditions` < 2.
std::vector<std::vector<int>> williams_design(int conditions);

/// One participant's place in the design.
struct Assignment {
  std::string participant;  ///< the participant's id, as given
  std::vector<int> order;   ///< conditions in the order the participant meets them (0-based)
  int sequence = 0;         ///< the design row (0-based) the order is taken from
};

/// The orders of all participants.
struct DesignPlan {
  std::vector<Assignment> assignments;  ///< one per participant, in the given order
  std::size_t sequences = 0;            ///< rows of the Williams design
  bool balanced = true;                 ///< participants a multiple of `sequences`
  /// Empty when balanced; otherwise one line such as
  /// "10 participants over 6 sequences: sequences 1-4 used twice, 5-6 once; position counts per
  /// condition: 0: 3/3/4, 1: 3/4/3, 2: 4/3/3 (times at positions 1/2/3)".
  /// Sequences and positions are numbered from 1 in this text (Assignment::sequence is 0-based).
  std::string imbalance;
};

/// Participant i gets row i mod rows of williams_design(conditions). Throws std::invalid_argument
/// for no participants, an empty id, a duplicate id (naming it and both places), or `conditions` < 2.
DesignPlan assign_orders(const std::vector<std::string>& participants, int conditions);

/// What a participant is told about the session at `position` (0-based, the order in which they
/// meet the conditions): "robot A", "robot B", ..., "robot Z", "robot AA", ... The label depends on
/// the position only, so it never reveals the condition. Throws std::invalid_argument for a
/// negative position.
std::string blind_label(int position);

}  // namespace grpo::study
