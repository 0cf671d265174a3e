#pragma once
/// \file
/// Which of several `grpo serve` instances holds a user (torch-free): the one rule that `grpo route`
/// and any client that picks an instance itself must agree on (docs/robot.md "Several instances").
///
/// The shard is Lamping and Veach's jump consistent hash ("A Fast, Minimal Memory, Consistent Hash
/// Algorithm", 2014) of the 64-bit FNV-1a hash of the user name's bytes. It depends on the name and
/// the number of instances only, so every client, run and host computes the same one, and a Python
/// client can do it in ten lines (docs/robot.md gives them). Growing from N to N + 1 instances moves
/// about 1 / (N + 1) of the users, each to the new instance; no other user moves.
///
/// Example:
///
///     const std::vector<std::string> routers = {"tcp://host-a:5570", "tcp://host-b:5570"};
///     const auto& endpoint = routers[grpo::online::user_shard("ann", routers.size())];

#include <cstddef>
#include <cstdint>
#include <string_view>

namespace grpo::online {

/// FNV-1a, 64 bits, of the bytes of `text` (offset basis 14695981039346656037, prime 1099511628211).
std::uint64_t fnv1a_64(std::string_view text);

/// Lamping and Veach's jump consistent hash: the bucket in [0, buckets) of `key`. Throws
/// std::invalid_argument for 0 buckets.
std::size_t jump_consistent_hash(std::uint64_t key, std::size_t buckets);

/// The instance in [0, shards) that holds `user`: jump_consistent_hash(fnv1a_64(user), shards).
std::size_t user_shard(std::string_view user, std::size_t shards);

}  // namespace grpo::online
