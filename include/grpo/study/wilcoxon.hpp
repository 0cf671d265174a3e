#pragma once
/// \file
/// The Wilcoxon signed-rank test for paired samples (a within-subjects study: each participant's
/// answer under one condition against their answer under the other). A pure function, torch-free.
///
/// What is computed, for x and y of equal length n:
///
///  - d_i = x_i - y_i. Zero differences follow Pratt's method: all n |d_i| are ranked together
///    (zeros included, so they take the lowest ranks), then the zeros' ranks are dropped.
///    Equal |d_i| (exact equality) share the mean of their ranks (midranks).
///  - W+ = the sum of the ranks of the positive d_i, W- = that of the negative d_i, and the
///    statistic T = min(W+, W-). m = the number of nonzero d_i.
///  - m <= 20: the exact p-value under the null hypothesis that every nonzero d_i is as likely
///    positive as negative, counting all 2^m sign assignments of the m nonzero ranks (as they are,
///    midranks included): p = min(1, 2 * #{assignments with W+ <= T} / 2^m). By symmetry this is
///    2 * P(W+ <= T) = P(W+ <= T or W- <= T) whenever T is below the midpoint; at the midpoint
///    the cap gives 1. Midranks are halves, so the comparison uses doubled ranks as integers.
///    This is what scipy.stats.wilcoxon(x, y, zero_method="pratt") computes for small samples
///    (its exact distribution without ties or zeros, its exact permutation test with them).
///    z is NaN.
///  - m > 20: the normal approximation with Pratt's mean and variance (Cureton 1967) and the tie
///    correction, as scipy.stats.wilcoxon(x, y, zero_method="pratt", correction=False,
///    method="asymptotic"): with n0 = the number of zeros (n counts them),
///        mean = (n(n+1) - n0(n0+1)) / 4
///        var  = (n(n+1)(2n+1) - n0(n0+1)(2n0+1)) / 24 - sum over groups of tied nonzero |d| of
///               (t^3 - t) / 48
///        z    = -|W+ - mean| / sqrt(var)        (reported <= 0, as scipy reports it)
///        p    = 2 * Phi(z) = erfc(|z| / sqrt 2)
///    No continuity correction.
///
/// Edge cases: x and y of different lengths, or a value that is not finite, throw
/// std::invalid_argument. No pairs, or no nonzero difference (all pairs equal): W+ = W- = T = 0,
/// method "exact", p = 1 (the single, empty sign assignment), z NaN.
///
/// Example (the paper's "Emotions matched speech", agree/neutral/disagree as 1/0/-1, x = GRPO,
/// y = Baseline for five participants):
///
///     const auto r = grpo::study::wilcoxon_signed_rank({1, 1, 0, 1, -1}, {0, -1, 0, 0, -1});
///     // d = 1, 2, 0, 1, 0: zeros take ranks 1-2, the 1s 3.5, the 2 rank 5
///     r.w_plus;    // 12 (3.5 + 5 + 3.5)
///     r.w_minus;   // 0
///     r.p_value;   // 0.25 (2 * 1/8: only the all-negative assignment has W+ <= 0)

#include <cstddef>
#include <string>
#include <vector>

namespace grpo::study {

/// The result of wilcoxon_signed_rank(); see the file comment.
struct WilcoxonResult {
  std::size_t n = 0;        ///< pairs
  std::size_t nonzero = 0;  ///< pairs with x != y (m)
  double w_plus = 0.0;      ///< sum of the ranks of positive x - y
  double w_minus = 0.0;     ///< sum of the ranks of negative x - y
  double statistic = 0.0;   ///< min(W+, W-)
  double z = 0.0;           ///< normal approximation's z (<= 0); NaN when exact
  double p_value = 1.0;     ///< two-sided
  std::string method;       ///< "exact" (m <= 20) or "normal"
};

/// The largest number of nonzero differences with an exact p-value.
inline constexpr std::size_t kWilcoxonExactLimit = 20;

/// The two-sided Wilcoxon signed-rank test of x against y (d = x - y); see the file comment.
WilcoxonResult wilcoxon_signed_rank(const std::vector<double>& x, const std::vector<double>& y);

}  // namespace grpo::study
