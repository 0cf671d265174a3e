#pragma once
/// \file
/// Percentiles of a sample of times (torch-free): the one definition `grpo report`, `grpo bench` and
/// `grpo load` use.
///
/// Nearest rank: the p-th percentile is the smallest value with at least p% of the sample at or
/// below it, so it is always a value that was measured; p = 50 is what these tools call the
/// median (for an even count the lower of the two middle values, not their mean).
///
///     grpo::data::percentile({4, 1, 3, 2}, 50);   // 2
///     grpo::data::percentile({4, 1, 3, 2}, 90);   // 4

#include <optional>
#include <vector>

namespace grpo::data {

/// The p-th nearest-rank percentile, p in (0, 100]; std::nullopt for an empty sample. Throws
/// std::invalid_argument for p outside (0, 100] (or NaN).
std::optional<double> percentile(std::vector<double> sample, double p);

/// Several percentiles of one sample, sorted once; empty optionals for an empty sample.
std::vector<std::optional<double>> percentiles(std::vector<double> sample, const std::vector<double>& ps);

}  // namespace grpo::data
