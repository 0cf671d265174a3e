#include "online/manager_options.hpp"

#include "data/random.hpp"
#include "detail/enum_names.hpp"
#include "detail/fnv1a.hpp"

#include <stdexcept>
#include <string>

namespace grpo::online::detail {

void check_options(const OnlineOptions& o) {
  auto fail = [](const std::string& m) { throw std::invalid_argument("online: " + m); };
  if (o.policy_dir.empty()) fail("a policy directory is needed");
  if (o.precision == Precision::kBFloat16 && (o.kernels == MatmulKernels::kBlas || o.device.rfind("cpu", 0) != 0))
    fail("bfloat16 precision runs on oneDNN's CPU kernels: use it with device cpu and kernels auto or onednn");
  if (o.state_dir.empty() && !o.no_update) fail("a state directory is needed (only an evaluation with no_update runs without one)");
  if (o.group_size < 2) fail("group size must be at least 2, got " + std::to_string(o.group_size));
  if (!(o.temperature > 0)) fail("temperature must be positive");
  if (o.batch_turns < 1) fail("batch must be at least 1 turn");
  if (o.max_batch_turns != 0 && o.max_batch_turns < o.batch_turns)
    fail("max batch (" + std::to_string(o.max_batch_turns) + " turns) must be 0 or at least the batch (" +
         std::to_string(o.batch_turns) + ")");
  if (o.update_epochs < 1) fail("update epochs must be at least 1");
  if (!(o.update_min_share > 0 && o.update_min_share < 1))
    fail("the update's share while decisions run must be between 0 and 1 (exclusive), got " + std::to_string(o.update_min_share));
  if (!(o.learning_rate > 0)) fail("learning rate must be positive");
  if (o.weight_decay < 0) fail("weight decay must be >= 0");
  if (!(o.clip_epsilon > 0 && o.clip_epsilon < 1)) fail("clip epsilon must be in (0, 1)");
  if (o.kl_coef < 0) fail("KL coefficient must be >= 0");
  if (o.feedback_window < 1) fail("feedback window must be at least 1 turn");
  if (o.lora_rank < 1 || o.top_layers < 1 || !(o.lora_alpha > 0)) fail("LoRA rank, alpha and top layers must be positive");
  if (o.replay_turns < 0) fail("replay turns must be >= 0");
  if (o.replay_memory < 1) fail("replay memory must be at least 1 turn");
}

std::size_t max_batch_turns(const OnlineOptions& o) {
  return static_cast<std::size_t>(o.max_batch_turns > 0 ? o.max_batch_turns : 4 * o.batch_turns);
}

}  // namespace grpo::online::detail

namespace grpo::online {

namespace {
const grpo::detail::EnumNames<AnswerDurability>& durabilities_table() {
  static const grpo::detail::EnumNames<AnswerDurability> table = {{"disk", AnswerDurability::kDisk},
                                                                  {"os", AnswerDurability::kOs}};
  return table;
}
}  // namespace

AnswerDurability parse_answer_durability(const std::string& name) {
  return grpo::detail::parse_named(durabilities_table(), name, "answer durability", "");
}

const char* answer_durability_name(AnswerDurability durability) {
  for (const auto& [name, value] : durabilities_table())
    if (value == durability) return name.c_str();
  throw std::logic_error("an answer durability without a name");
}

std::vector<std::string> answer_durability_names() { return grpo::detail::names_of(durabilities_table()); }

void use_paper_learner(OnlineOptions& o) {
  o.group_size = 4;
  o.candidates = rl::CandidateDraw::kSampled;
  o.display = rl::DisplayRule::kUniform;
  o.objective = rl::GrpoObjective::kSampledGroups;
  o.scale_rewards = rl::AdvantageScaling::kGroup;
  o.replay_turns = 0;
  o.kl_coef = 0.04;
  o.learning_rate = 5e-3;
}

std::uint64_t user_seed(std::uint64_t seed, const std::string& user) {
  grpo::detail::Fnv1a name;
  name.add(user);
  std::uint64_t state = seed ^ name.h;
  return data::detail::splitmix64(state);
}

}  // namespace grpo::online
