#include "grpo/study/wilcoxon.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace grpo::study {

WilcoxonResult wilcoxon_signed_rank(const std::vector<double>& x, const std::vector<double>& y) {
  if (x.size() != y.size())
    throw std::invalid_argument("wilcoxon_signed_rank: x has " + std::to_string(x.size()) + " values, y has " +
                                std::to_string(y.size()) + " (pairs must line up)");
  const std::size_t n = x.size();
  std::vector<double> d(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i]))
      throw std::invalid_argument("wilcoxon_signed_rank: pair " + std::to_string(i + 1) + " is not finite");
    d[i] = x[i] - y[i];
  }

  // Doubled midranks of |d| over all n (Pratt: zeros included): a tie group at 1-based ranks
  // a..b gets (a + b) / 2, doubled a + b, an integer.
  std::vector<std::size_t> idx(n);
  std::iota(idx.begin(), idx.end(), std::size_t{0});
  std::sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return std::fabs(d[a]) < std::fabs(d[b]); });
  std::vector<std::int64_t> rank2(n);
  double tie_term = 0.0;  // sum of t^3 - t over tie groups of nonzero |d|
  std::size_t zeros = 0;
  for (std::size_t i = 0; i < n;) {
    std::size_t j = i;
    while (j + 1 < n && std::fabs(d[idx[j + 1]]) == std::fabs(d[idx[i]])) ++j;
    const auto r2 = static_cast<std::int64_t>(i + 1 + j + 1);
    for (std::size_t k = i; k <= j; ++k) rank2[idx[k]] = r2;
    const auto t = static_cast<double>(j - i + 1);
    if (d[idx[i]] == 0.0) zeros = j - i + 1;
    else tie_term += t * t * t - t;
    i = j + 1;
  }

  WilcoxonResult r;
  r.n = n;
  r.nonzero = n - zeros;
  std::int64_t plus2 = 0, minus2 = 0;
  std::vector<std::int64_t> nonzero_ranks2;
  for (std::size_t i = 0; i < n; ++i) {
    if (d[i] > 0) plus2 += rank2[i];
    if (d[i] < 0) minus2 += rank2[i];
    if (d[i] != 0) nonzero_ranks2.push_back(rank2[i]);
  }
  r.w_plus = static_cast<double>(plus2) / 2.0;
  r.w_minus = static_cast<double>(minus2) / 2.0;
  const std::int64_t t2 = std::min(plus2, minus2);
  r.statistic = static_cast<double>(t2) / 2.0;

  if (r.nonzero <= kWilcoxonExactLimit) {
    // Counting the 2^m sign assignments by the (doubled) W+ they give: ways[s] = number of subsets
    // of the nonzero ranks whose doubled sum is s. Same counts as enumerating every assignment.
    const std::int64_t total2 = plus2 + minus2;
    std::vector<double> ways(static_cast<std::size_t>(total2) + 1, 0.0);
    ways[0] = 1.0;
    std::int64_t reach = 0;
    for (const auto r2 : nonzero_ranks2) {
      for (std::int64_t s = reach; s >= 0; --s)
        if (ways[static_cast<std::size_t>(s)] != 0.0) ways[static_cast<std::size_t>(s + r2)] += ways[static_cast<std::size_t>(s)];
      reach += r2;
    }
    double at_most = 0.0;
    for (std::int64_t s = 0; s <= t2; ++s) at_most += ways[static_cast<std::size_t>(s)];
    const double assignments = std::ldexp(1.0, static_cast<int>(r.nonzero));
    r.p_value = std::min(1.0, 2.0 * at_most / assignments);
    r.z = std::numeric_limits<double>::quiet_NaN();
    r.method = "exact";
    return r;
  }

  const auto nn = static_cast<double>(n), n0 = static_cast<double>(zeros);
  const double mean = (nn * (nn + 1.0) - n0 * (n0 + 1.0)) / 4.0;
  const double var = (nn * (nn + 1.0) * (2.0 * nn + 1.0) - n0 * (n0 + 1.0) * (2.0 * n0 + 1.0)) / 24.0 - tie_term / 48.0;
  // var is the variance of W+ over the sign assignments, the sum of (midrank^2 / 4) over the m
  // nonzero ranks, so it is positive here (m > 20).
  r.z = -std::fabs(r.w_plus - mean) / std::sqrt(var);
  r.p_value = std::min(1.0, std::erfc(std::fabs(r.z) / std::sqrt(2.0)));
  r.method = "normal";
  return r;
}

}  // namespace grpo::study
