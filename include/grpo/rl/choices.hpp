#pragma once
/// \file
/// The named choices of a GRPO learner (torch-free): which candidate is shown, how rewards are
/// scaled, which surrogate is maximised, how the candidates are drawn. One enum each, with the one
/// spelling of its names that options, command lines, logs and reports use.
///
/// Example:
///
///     auto rule = grpo::rl::parse_display_rule("most-probable");   // DisplayRule::kMostProbable
///     std::string name = grpo::rl::display_rule_name(rule);        // "most-probable"
///     grpo::rl::display_rule_names();                               // {"uniform", "most-probable", "sampled"}
///
/// Every parse_* throws std::invalid_argument naming the value and the accepted names.

#include <string>
#include <vector>

namespace grpo::rl {

/// Which candidate the robot shows ("uniform", "most-probable", "sampled").
enum class DisplayRule {
  kUniform,       ///< uniformly among the G candidates (the paper)
  kMostProbable,  ///< the candidate with the highest probability
  kSampled,       ///< one candidate drawn with probability proportional to its probability
};

/// How rewards are normalised within a group ("group", "batch", "none"); the all-classes objective
/// takes the same choice with the policy's expectation and deviation over the classes
/// (grpo/rl/loss.hpp grpo_loss_all_classes).
enum class AdvantageScaling {
  kGroup,  ///< (R - mean_group) / (std_group + eps)       (GRPO, TRL's "group")
  kBatch,  ///< (R - mean_group) / (std_batch + eps)       (TRL's "batch")
  kNone,   ///< R - mean_group                             (Dr. GRPO)
};

/// Which surrogate an update maximises ("sampled", "all-classes").
enum class GrpoObjective {
  kSampledGroups,  ///< the paper: G sampled candidates per input, group-normalised advantages
  kAllClasses,     ///< the exact expectation over every class under the sampling policy
};

/// How the G candidates of a turn are drawn ("sampled", "distinct").
enum class CandidateDraw {
  kSampled,   ///< independently from the policy, with replacement (the paper)
  kDistinct,  ///< without replacement: G different classes (needs G <= the number of classes)
};

DisplayRule parse_display_rule(const std::string& name);
std::string display_rule_name(DisplayRule rule);
std::vector<std::string> display_rule_names();

AdvantageScaling parse_advantage_scaling(const std::string& name);
std::string advantage_scaling_name(AdvantageScaling scaling);
std::vector<std::string> advantage_scaling_names();

GrpoObjective parse_objective(const std::string& name);
std::string objective_name(GrpoObjective objective);
std::vector<std::string> objective_names();

CandidateDraw parse_candidate_draw(const std::string& name);
std::string candidate_draw_name(CandidateDraw draw);
std::vector<std::string> candidate_draw_names();

}  // namespace grpo::rl
