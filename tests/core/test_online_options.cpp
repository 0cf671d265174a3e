// OnlineOptions' learner defaults and the paper's learner (grpo/online/emotion_manager.hpp): the
// values docs/online.md gives, and use_paper_learner() changes the learner's fields only.

#include <grpo/online/emotion_manager.hpp>

#include <doctest/doctest.h>

namespace online = grpo::online;
namespace rl = grpo::rl;

TEST_CASE("online options: the default learner, and the paper's one flag away") {
  online::OnlineOptions o;
  CHECK(o.group_size == 4);
  CHECK(o.candidates == rl::CandidateDraw::kDistinct);
  CHECK(o.display == rl::DisplayRule::kMostProbable);
  CHECK(o.objective == rl::GrpoObjective::kAllClasses);
  CHECK(o.scale_rewards == rl::AdvantageScaling::kNone);
  CHECK(o.replay_turns == 32);
  CHECK(o.kl_coef == doctest::Approx(0.04));
  CHECK(o.learning_rate == doctest::Approx(5e-3));

  o.policy_dir = "models/default/policy";
  o.batch_turns = 5;
  o.group_size = 6;
  o.replay_turns = 7;
  o.kl_coef = 0.1;
  o.learning_rate = 1e-3;
  online::use_paper_learner(o);
  CHECK(o.group_size == 4);
  CHECK(o.candidates == rl::CandidateDraw::kSampled);
  CHECK(o.display == rl::DisplayRule::kUniform);
  CHECK(o.objective == rl::GrpoObjective::kSampledGroups);
  CHECK(o.scale_rewards == rl::AdvantageScaling::kGroup);
  CHECK(o.replay_turns == 0);
  CHECK(o.kl_coef == doctest::Approx(0.04));
  CHECK(o.learning_rate == doctest::Approx(5e-3));
  // Not the learner's: left as they were.
  CHECK(o.policy_dir == "models/default/policy");
  CHECK(o.batch_turns == 5);
}
