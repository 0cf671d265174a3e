// The learner's named choices (grpo/rl/choices.hpp): every name parses to its value and back, the
// names are those of the command line, and an unknown one is refused naming what is accepted.

#include <grpo/rl/choices.hpp>

#include <doctest/doctest.h>

#include <stdexcept>
#include <string>
#include <vector>

namespace rl = grpo::rl;

namespace {

template <class Parse, class Name>
void check_round_trip(const std::vector<std::string>& names, Parse parse, Name name) {
  for (const auto& n : names) {
    CAPTURE(n);
    CHECK(name(parse(n)) == n);
  }
}

}  // namespace

TEST_CASE("rl choices: names round-trip, in the command line's order") {
  CHECK(rl::display_rule_names() == std::vector<std::string>{"uniform", "most-probable", "sampled"});
  CHECK(rl::advantage_scaling_names() == std::vector<std::string>{"group", "batch", "none"});
  CHECK(rl::objective_names() == std::vector<std::string>{"sampled", "all-classes"});
  CHECK(rl::candidate_draw_names() == std::vector<std::string>{"sampled", "distinct"});
  check_round_trip(rl::display_rule_names(), rl::parse_display_rule, rl::display_rule_name);
  check_round_trip(rl::advantage_scaling_names(), rl::parse_advantage_scaling, rl::advantage_scaling_name);
  check_round_trip(rl::objective_names(), rl::parse_objective, rl::objective_name);
  check_round_trip(rl::candidate_draw_names(), rl::parse_candidate_draw, rl::candidate_draw_name);
  CHECK(rl::parse_display_rule("most-probable") == rl::DisplayRule::kMostProbable);
  CHECK(rl::parse_advantage_scaling("none") == rl::AdvantageScaling::kNone);
  CHECK(rl::parse_objective("all-classes") == rl::GrpoObjective::kAllClasses);
  CHECK(rl::parse_candidate_draw("distinct") == rl::CandidateDraw::kDistinct);
}

TEST_CASE("rl choices: an unknown name is refused with the accepted ones") {
  CHECK_THROWS_WITH_AS(rl::parse_display_rule("random"),
                       "unknown display rule 'random' (expected uniform, most-probable or sampled)", std::invalid_argument);
  CHECK_THROWS_WITH_AS(rl::parse_advantage_scaling("Group"),
                       "unknown reward scaling 'Group' (expected group, batch or none)", std::invalid_argument);
  CHECK_THROWS_WITH_AS(rl::parse_objective(""), "unknown objective '' (expected sampled or all-classes)",
                       std::invalid_argument);
}
