#include "grpo/rl/choices.hpp"

#include "detail/enum_names.hpp"

#include <stdexcept>

namespace grpo::rl {
namespace {

using grpo::detail::EnumNames;

const EnumNames<DisplayRule>& display_rules_table() {
  static const EnumNames<DisplayRule> table = {
      {"uniform", DisplayRule::kUniform}, {"most-probable", DisplayRule::kMostProbable}, {"sampled", DisplayRule::kSampled}};
  return table;
}
const EnumNames<AdvantageScaling>& scalings_table() {
  static const EnumNames<AdvantageScaling> table = {
      {"group", AdvantageScaling::kGroup}, {"batch", AdvantageScaling::kBatch}, {"none", AdvantageScaling::kNone}};
  return table;
}
const EnumNames<GrpoObjective>& objectives_table() {
  static const EnumNames<GrpoObjective> table = {{"sampled", GrpoObjective::kSampledGroups},
                                                 {"all-classes", GrpoObjective::kAllClasses}};
  return table;
}
const EnumNames<CandidateDraw>& draws_table() {
  static const EnumNames<CandidateDraw> table = {{"sampled", CandidateDraw::kSampled}, {"distinct", CandidateDraw::kDistinct}};
  return table;
}

template <class E>
E parse_in(const EnumNames<E>& table, const std::string& name, const char* what) {
  return grpo::detail::parse_named(table, name, what, "expected");
}

}  // namespace

DisplayRule parse_display_rule(const std::string& name) { return parse_in(display_rules_table(), name, "display rule"); }
std::string display_rule_name(DisplayRule rule) { return grpo::detail::name_of(display_rules_table(), rule); }
std::vector<std::string> display_rule_names() { return grpo::detail::names_of(display_rules_table()); }

AdvantageScaling parse_advantage_scaling(const std::string& name) { return parse_in(scalings_table(), name, "reward scaling"); }
std::string advantage_scaling_name(AdvantageScaling scaling) { return grpo::detail::name_of(scalings_table(), scaling); }
std::vector<std::string> advantage_scaling_names() { return grpo::detail::names_of(scalings_table()); }

GrpoObjective parse_objective(const std::string& name) { return parse_in(objectives_table(), name, "objective"); }
std::string objective_name(GrpoObjective objective) { return grpo::detail::name_of(objectives_table(), objective); }
std::vector<std::string> objective_names() { return grpo::detail::names_of(objectives_table()); }

CandidateDraw parse_candidate_draw(const std::string& name) { return parse_in(draws_table(), name, "candidates"); }
std::string candidate_draw_name(CandidateDraw draw) { return grpo::detail::name_of(draws_table(), draw); }
std::vector<std::string> candidate_draw_names() { return grpo::detail::names_of(draws_table()); }

}  // namespace grpo::rl
