#include "grpo/data/percentiles.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace grpo::data {

std::vector<std::optional<double>> percentiles(std::vector<double> sample, const std::vector<double>& ps) {
  for (double p : ps)
    if (!(p > 0 && p <= 100)) throw std::invalid_argument("percentile " + std::to_string(p) + " is outside (0, 100]");
  std::vector<std::optional<double>> out(ps.size());
  if (sample.empty()) return out;
  std::sort(sample.begin(), sample.end());
  const auto n = static_cast<double>(sample.size());
  for (std::size_t k = 0; k < ps.size(); ++k) {
    // rank = ceil(p/100 * n), computed so that p% of n that is a whole number stays one (50% of 4 is 2).
    const double exact = ps[k] * n / 100.0;
    auto rank = static_cast<std::size_t>(std::ceil(exact - 1e-9 * std::max(1.0, exact)));
    rank = std::min(std::max<std::size_t>(rank, 1), sample.size());
    out[k] = sample[rank - 1];
  }
  return out;
}

std::optional<double> percentile(std::vector<double> sample, double p) {
  return percentiles(std::move(sample), {p}).front();
}

}  // namespace grpo::data
