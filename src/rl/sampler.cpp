#include "grpo/rl/sampler.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <stdexcept>

namespace grpo::rl {

GroupSample sample_groups(const at::Tensor& logits, const SamplerOptions& options, at::Generator generator) {
  if (logits.dim() != 2) throw std::invalid_argument("sample_groups: logits must be [B, K]");
  const auto B = logits.size(0), K = logits.size(1), G = options.group_size;
  if (G < 1) throw std::invalid_argument("sample_groups: group size must be >= 1, got " + std::to_string(G));
  if (!(options.temperature > 0)) throw std::invalid_argument("sample_groups: temperature must be positive");
  if (!options.with_replacement && G > K)
    throw std::invalid_argument("sample_groups: " + std::to_string(G) + " candidates without replacement from " +
                                std::to_string(K) + " classes");
  at::NoGradGuard no_grad;
  GroupSample s;
  s.log_probs = at::log_softmax(logits.detach().to(at::kFloat) / options.temperature, -1);  // [B, K]
  const auto probs = s.log_probs.exp();
  s.candidates = at::multinomial(probs, G, options.with_replacement, generator);  // [B, G]
  s.logp = s.log_probs.gather(1, s.candidates);                                    // [B, G]
  switch (options.display) {
    case DisplayRule::kUniform:
      s.displayed = at::randint(G, {B}, generator, at::TensorOptions().dtype(at::kLong).device(logits.device()));
      break;
    case DisplayRule::kMostProbable:
      s.displayed = s.logp.argmax(1);
      break;
    case DisplayRule::kSampled:
      s.displayed = at::multinomial(s.logp.exp(), 1, /*replacement=*/true, generator).squeeze(1);
      break;
  }
  s.displayed_class = s.candidates.gather(1, s.displayed.unsqueeze(1)).squeeze(1);
  return s;
}

}  // namespace grpo::rl
