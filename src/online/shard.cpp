#include "grpo/online/shard.hpp"

#include <stdexcept>

namespace grpo::online {

// FNV-1a as published (not detail::Fnv1a, the fingerprints' hash, whose offset basis differs and
// cannot change without changing every fingerprint).
std::uint64_t fnv1a_64(std::string_view text) {
  std::uint64_t h = 14695981039346656037ULL;
  for (const unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return h;
}

std::size_t jump_consistent_hash(std::uint64_t key, std::size_t buckets) {
  if (buckets == 0) throw std::invalid_argument("jump_consistent_hash: no buckets");
  // The paper's loop: a bucket number that jumps forward while it stays below `buckets`, each jump
  // drawn from a 64-bit linear congruential generator seeded by the key.
  std::int64_t b = -1, j = 0;
  while (j < static_cast<std::int64_t>(buckets)) {
    b = j;
    key = key * 2862933555777941757ULL + 1;
    j = static_cast<std::int64_t>(static_cast<double>(b + 1) * (static_cast<double>(1LL << 31) / static_cast<double>((key >> 33) + 1)));
  }
  return static_cast<std::size_t>(b);
}

std::size_t user_shard(std::string_view user, std::size_t shards) { return jump_consistent_hash(fnv1a_64(user), shards); }

}  // namespace grpo::online
