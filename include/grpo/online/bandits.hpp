#pragma once
/// \file
/// Linear contextual bandits: the peers an online learner must beat (torch-free, deterministic).
///
/// Each turn the bandit sees a feature vector x (for example a policy's frozen, mean-pooled encoder
/// output, standardised, with a constant 1 appended) and, per arm (emotion class), a prior offset
/// from the policy; it shows one arm and learns from the yes/no answer about that arm only. Arms are
/// disjoint: each has its own parameters.
///
/// - LinUcb (Li et al. 2010, disjoint): reward r ~ offset_k + theta_k . x, ridge regression of
///   r - offset_k per arm (A_k = ridge I + sum x x^T, kept as its inverse by Sherman-Morrison),
///   score_k = offset_k + theta_k . x + alpha sqrt(x^T A_k^-1 x); the highest score is shown.
/// - LogisticThompson (Chapelle and Li 2011): P(yes | x, k) = sigmoid(offset_k + theta_k . x),
///   a Gaussian prior N(0, I / prior_precision), the Laplace approximation of the posterior refit by
///   Newton's method after each answer; a theta_k is drawn from each arm's posterior and the arm
///   with the highest sampled probability is shown.
///
/// Example:
///
///     grpo::online::LinUcb ucb(6, x.size(), {/*alpha=*/0.5, /*ridge=*/1.0});
///     int shown = ucb.choose(x, probs);          // the policy's probabilities as offsets
///     ucb.update(x, shown, approved ? 1.0 : 0.0, probs[shown]);

#include <cstdint>
#include <vector>

namespace grpo::online {

struct LinUcbOptions {
  double alpha = 1.0;  ///< exploration bonus scale
  double ridge = 1.0;  ///< lambda of the ridge regression
};

class LinUcb {
 public:
  LinUcb(std::size_t arms, std::size_t dim, const LinUcbOptions& options);
  /// Scores of every arm for features `x` [dim] and offsets [arms].
  std::vector<double> scores(const std::vector<double>& x, const std::vector<double>& offsets) const;
  /// The arm with the highest score (the lowest index among equals).
  int choose(const std::vector<double>& x, const std::vector<double>& offsets) const;
  /// The answer `reward` about `arm`, whose offset was `offset` when it was shown.
  void update(const std::vector<double>& x, int arm, double reward, double offset);
  /// Arm k's current estimate theta_k [dim].
  std::vector<double> theta(int arm) const;

 private:
  std::size_t arms_, dim_;
  LinUcbOptions options_;
  std::vector<std::vector<double>> a_inv_;  // per arm, row-major [dim, dim]
  std::vector<std::vector<double>> b_;      // per arm [dim]
};

struct LogisticThompsonOptions {
  double prior_precision = 1.0;  ///< of the Gaussian prior on each theta_k
  double scale = 1.0;            ///< posterior draws are mean + scale * (posterior noise); 0 = greedy
  int newton_steps = 5;          ///< per refit, from the previous mean
};

class LogisticThompson {
 public:
  LogisticThompson(std::size_t arms, std::size_t dim, const LogisticThompsonOptions& options);
  /// Draws theta_k from each arm's posterior (advancing `rng`, splitmix64) and returns the arm
  /// with the highest sampled log-odds offset_k + theta_k . x.
  int choose(const std::vector<double>& x, const std::vector<double>& offsets, std::uint64_t& rng) const;
  /// Adds the answer and refits arm `arm`'s posterior.
  void update(const std::vector<double>& x, int arm, bool approved, double offset);
  /// Posterior mean of arm k [dim].
  const std::vector<double>& mean(int arm) const;
  /// P(yes) under the posterior mean.
  double probability(const std::vector<double>& x, int arm, double offset) const;

 private:
  struct Arm {
    std::vector<std::vector<double>> xs;
    std::vector<double> offsets, ys;
    std::vector<double> mean;
    std::vector<double> chol;  // lower Cholesky factor of the posterior precision, row-major
  };
  void refit(Arm& arm) const;
  std::size_t dim_;
  LogisticThompsonOptions options_;
  std::vector<Arm> arms_;
};

}  // namespace grpo::online
