// Nearest-rank percentiles: the one definition of grpo report, grpo bench and grpo load, by hand.

#include <grpo/data/percentiles.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <stdexcept>

using grpo::data::percentile;
using grpo::data::percentiles;

TEST_CASE("percentiles by nearest rank: always a measured value, the median of an even count the lower middle") {
  CHECK(*percentile({4, 1, 3, 2}, 50) == 2);  // ceil(0.5 * 4) = 2nd smallest
  CHECK(*percentile({4, 1, 3, 2}, 25) == 1);
  CHECK(*percentile({4, 1, 3, 2}, 26) == 2);
  CHECK(*percentile({4, 1, 3, 2}, 90) == 4);
  CHECK(*percentile({4, 1, 3, 2}, 100) == 4);
  CHECK(*percentile({7, 5, 6}, 50) == 6);
  CHECK(*percentile({9}, 0.1) == 9);
  // 100 values 1..100: the p-th percentile is p itself (no rounding up of whole ranks).
  std::vector<double> hundred;
  for (int i = 100; i >= 1; --i) hundred.push_back(i);
  const auto at = percentiles(hundred, {50, 90, 95, 99, 99.5});
  CHECK(*at[0] == 50);
  CHECK(*at[1] == 90);
  CHECK(*at[2] == 95);
  CHECK(*at[3] == 99);
  CHECK(*at[4] == 100);
  CHECK_FALSE(percentile({}, 50).has_value());
  CHECK(percentiles({}, {50, 99}).size() == 2);
  CHECK_THROWS_WITH_AS(percentile({1}, 0), doctest::Contains("outside (0, 100]"), std::invalid_argument);
  CHECK_THROWS_AS(percentile({1}, 101), std::invalid_argument);
  CHECK_THROWS_AS(percentile({1}, std::nan("")), std::invalid_argument);
}
