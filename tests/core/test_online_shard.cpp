// Which grpo serve instance holds a user (grpo/online/shard.hpp): the published hash functions'
// known values, and the properties grpo route relies on.

#include <grpo/online/shard.hpp>

#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

using grpo::online::fnv1a_64;
using grpo::online::jump_consistent_hash;
using grpo::online::user_shard;

TEST_CASE("user_shard: FNV-1a 64 test vectors, and shards as docs/robot.md's Python computes them") {
  // The FNV reference's vectors.
  CHECK(fnv1a_64("") == 0xcbf29ce484222325ULL);
  CHECK(fnv1a_64("a") == 0xaf63dc4c8601ec8cULL);
  CHECK(fnv1a_64("foobar") == 0x85944171f73967e8ULL);
  // Computed with the ten-line Python of docs/robot.md (an implementation of its own).
  const std::map<std::string, std::vector<std::size_t>> expected = {
      {"ann", {0, 1, 2, 4, 4}}, {"ben", {0, 1, 1, 4, 8}}, {"cat", {0, 1, 1, 1, 7}},
      {"user0", {0, 0, 0, 0, 7}}, {"user1", {0, 0, 0, 3, 3}}, {"user7", {0, 1, 1, 1, 6}}};
  const std::vector<std::size_t> sizes = {1, 2, 3, 5, 10};
  for (const auto& [user, shards] : expected)
    for (std::size_t i = 0; i < sizes.size(); ++i) {
      CAPTURE(user);
      CAPTURE(sizes[i]);
      CHECK(user_shard(user, sizes[i]) == shards[i]);
    }
  CHECK_THROWS_AS(jump_consistent_hash(1, 0), std::invalid_argument);
}

TEST_CASE("user_shard: balanced, and growing by one instance moves only users to the new one") {
  constexpr int kUsers = 20000;
  for (std::size_t n = 1; n <= 8; ++n) {
    CAPTURE(n);
    std::vector<int> count(n + 1, 0);
    int moved = 0;
    for (int u = 0; u < kUsers; ++u) {
      const auto name = "child-" + std::to_string(u);
      const auto before = user_shard(name, n), after = user_shard(name, n + 1);
      REQUIRE(before < n);
      ++count[after];
      if (after != before) {
        CHECK(after == n);  // never between old instances
        ++moved;
      }
    }
    // About 1 / (n + 1) of the users move; each instance holds about kUsers / (n + 1).
    const double share = static_cast<double>(kUsers) / static_cast<double>(n + 1);
    CHECK(std::abs(moved - share) < 0.1 * share);
    for (const auto c : count) CHECK(std::abs(c - share) < 0.1 * share);
  }
}
