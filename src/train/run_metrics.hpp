#pragma once
// Private to the jobs behind grpo sft and grpo train: what metrics.json says about the ranks of a
// run (1 without a process group) and the collectives rank 0 took part in.

#include "grpo/train/distributed.hpp"

#include <nlohmann/json.hpp>

namespace grpo::train::detail {

inline void add_ranks(nlohmann::json& metrics, const ProcessGroup* group) {
  metrics["ranks"] = group != nullptr ? group->world_size() : 1;
  if (group == nullptr) return;
  const auto c = group->communication();
  metrics["communication"] = {{"collectives", c.collectives},
                              {"bytes", c.bytes},
                              {"seconds", c.seconds},
                              {"overlapped_buckets", c.overlapped_buckets},
                              {"overlap_backward", group->options().overlap_backward},
                              {"bucket_bytes", group->options().bucket_bytes}};
}

}  // namespace grpo::train::detail
