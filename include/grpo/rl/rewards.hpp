#pragma once
/// \file
/// Rewards of GRPO for the emotion policy (torch-level, pure functions). See docs/grpo.md.
///
/// Similarity-aware reward (online, the paper): one yes/no answer about the shown class s scores
/// every candidate c:
///
///     YES:  R(c) = 3 if c == s,  2 if similar(c, s),  0 otherwise
///     NO:   R(c) = 0 if c == s,  1 if similar(c, s),  2 otherwise
///
/// Proxy reward (offline bootstrap on labelled synthetic data, label y, sampling probabilities p):
///
///     R(c) = alpha * [c == y]                                   label agreement       (alpha = 1.0)
///          + beta  * (p(c) - max_{c' != c} p(c'))               confidence margin     (beta  = 0.02)
///          + gamma * [c == y or similar(c, y)]                  dialogue consistency  (gamma = 0.3)
///          + delta * (-p(c) log p(c) / log K)                   entropy regularisation (delta = 0.6)
///
/// Every term depends on the candidate's class, so none cancels under group normalisation.
///
/// Example:
///
///     auto config = grpo::rl::SimilarityRewardConfig::paper_default();
///     auto R = grpo::rl::similarity_rewards(candidates, shown_class, approved, config);   // [B, G]

#include "grpo/data/labels.hpp"

#include <ATen/core/Tensor.h>

#include <string>
#include <vector>

namespace grpo::rl {

/// The similarity-aware reward's values and the similarity relation over K classes.
///
/// JSON (`--reward-config FILE`):
///
///     {"version": 1, "yes": {"same": 3, "similar": 2, "other": 0}, "no": {"same": 0, "similar": 1, "other": 2},
///      "similar": [["interest_desire", "joy_hope"], ["anger_frustration", "disgust_surprise_alarm_fear"], ...]}
///
/// Pairs name classes by any spelling the label set accepts; the relation is symmetric.
struct SimilarityRewardConfig {
  double yes_same = 3, yes_similar = 2, yes_other = 0;
  double no_same = 0, no_similar = 1, no_other = 2;
  std::vector<std::vector<bool>> similar;  ///< [K][K], symmetric, false on the diagonal

  /// The default over the paper's six clusters (docs/grpo.md explains the choice):
  /// Interest/Desire~Joy/Hope, Joy/Hope~Understanding/Gratitude, Anger/Frustration~Disgust/Surprise/Fear,
  /// Anger/Frustration~Confusion/Sorrow/Boredom.
  static SimilarityRewardConfig paper_default();
  /// The same pairs found by name in `labels` (any order of classes); no pairs when a label set
  /// lacks one of the six clusters.
  static SimilarityRewardConfig paper_default(const data::LabelSet& labels);
  /// No similar pairs over K classes.
  static SimilarityRewardConfig none(std::size_t num_classes);
  static SimilarityRewardConfig parse(const std::string& json_text, const data::LabelSet& labels,
                                      const std::string& source = "reward config");
  static SimilarityRewardConfig load(const std::string& path, const data::LabelSet& labels);
  std::string to_json(const data::LabelSet& labels) const;
  std::size_t num_classes() const { return similar.size(); }
  /// [K, K] float: 1 where similar.
  at::Tensor similarity_matrix() const;
};

/// Rewards of candidates [B, G] given the shown class [B] and the answer [B] (bool, true = YES).
at::Tensor similarity_rewards(const at::Tensor& candidates, const at::Tensor& shown_class, const at::Tensor& approved,
                              const SimilarityRewardConfig& config);

/// The same for every class: [B, K] (for the all-classes objective).
at::Tensor similarity_rewards_all(const at::Tensor& shown_class, const at::Tensor& approved,
                                  const SimilarityRewardConfig& config);

/// Weights of the proxy reward's terms.
struct ProxyRewardOptions {
  double agreement_weight = 1.0;    ///< alpha
  double margin_weight = 0.02;      ///< beta (not the KL coefficient)
  double consistency_weight = 0.3;  ///< gamma
  double entropy_weight = 0.6;      ///< delta
};

/// Proxy rewards [B, K] of every class given labels [B] and the sampling probabilities [B, K];
/// gather with the candidates for [B, G]. `similar` supplies the consistency relation.
at::Tensor proxy_rewards_all(const at::Tensor& labels, const at::Tensor& probs, const SimilarityRewardConfig& similar,
                             const ProxyRewardOptions& options);

/// proxy_rewards_all gathered at the candidates: [B, G].
at::Tensor proxy_rewards(const at::Tensor& candidates, const at::Tensor& labels, const at::Tensor& probs,
                         const SimilarityRewardConfig& similar, const ProxyRewardOptions& options);

}  // namespace grpo::rl
