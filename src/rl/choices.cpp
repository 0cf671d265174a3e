#include "grpo/rl/choices.hpp"

#include <stdexcept>
#include <utility>

namespace grpo::rl {
namespace {

template <class E>
using Table = std::vector<std::pair<std::string, E>>;

const Table<DisplayRule>& display_rules() {
  static const Table<DisplayRule> t = {
      {"uniform", DisplayRule::kUniform}, {"most-probable", DisplayRule::kMostProbable}, {"sampled", DisplayRule::kSampled}};
  return t;
}
const Table<AdvantageScaling>& scalings() {
  static const Table<AdvantageScaling> t = {
      {"group", AdvantageScaling::kGroup}, {"batch", AdvantageScaling::kBatch}, {"none", AdvantageScaling::kNone}};
  return t;
}
const Table<GrpoObjective>& objectives() {
  static const Table<GrpoObjective> t = {{"sampled", GrpoObjective::kSampledGroups},
                                         {"all-classes", GrpoObjective::kAllClasses}};
  return t;
}
const Table<CandidateDraw>& draws() {
  static const Table<CandidateDraw> t = {{"sampled", CandidateDraw::kSampled}, {"distinct", CandidateDraw::kDistinct}};
  return t;
}

template <class E>
std::vector<std::string> names_of(const Table<E>& table) {
  std::vector<std::string> out;
  for (const auto& [name, value] : table) out.push_back(name);
  return out;
}

template <class E>
E parse_in(const Table<E>& table, const std::string& name, const char* what) {
  for (const auto& [n, value] : table)
    if (n == name) return value;
  std::string expected;
  for (std::size_t i = 0; i < table.size(); ++i)
    expected += (i == 0 ? "" : i + 1 == table.size() ? " or " : ", ") + table[i].first;
  throw std::invalid_argument(std::string("unknown ") + what + " '" + name + "' (expected " + expected + ")");
}

template <class E>
std::string name_in(const Table<E>& table, E value) {
  for (const auto& [name, v] : table)
    if (v == value) return name;
  throw std::logic_error("an enum value without a name");
}

}  // namespace

DisplayRule parse_display_rule(const std::string& name) { return parse_in(display_rules(), name, "display rule"); }
std::string display_rule_name(DisplayRule rule) { return name_in(display_rules(), rule); }
std::vector<std::string> display_rule_names() { return names_of(display_rules()); }

AdvantageScaling parse_advantage_scaling(const std::string& name) { return parse_in(scalings(), name, "reward scaling"); }
std::string advantage_scaling_name(AdvantageScaling scaling) { return name_in(scalings(), scaling); }
std::vector<std::string> advantage_scaling_names() { return names_of(scalings()); }

GrpoObjective parse_objective(const std::string& name) { return parse_in(objectives(), name, "objective"); }
std::string objective_name(GrpoObjective objective) { return name_in(objectives(), objective); }
std::vector<std::string> objective_names() { return names_of(objectives()); }

CandidateDraw parse_candidate_draw(const std::string& name) { return parse_in(draws(), name, "candidates"); }
std::string candidate_draw_name(CandidateDraw draw) { return name_in(draws(), draw); }
std::vector<std::string> candidate_draw_names() { return names_of(draws()); }

}  // namespace grpo::rl
