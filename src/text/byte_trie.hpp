#pragma once
// Private: a compact, read-only byte trie (keys are byte strings, values are non-negative ints).
// Used for the vocabulary (Viterbi lattice construction walks it one byte at a time) and for the
// user-defined symbols the normalizer must keep intact.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace grpo::text::detail {

class ByteTrie {
 public:
  static constexpr std::int32_t kRoot = 0;
  static constexpr std::int32_t kNone = -1;

  ByteTrie();
  /// Builds the trie. Keys must be non-empty and unique (std::invalid_argument otherwise).
  explicit ByteTrie(std::vector<std::pair<std::string, std::int32_t>> entries);

  /// Number of keys.
  std::size_t size() const { return num_keys_; }
  bool empty() const { return num_keys_ == 0; }

  /// The node reached from `node` over byte `label`, or kNone.
  std::int32_t child(std::int32_t node, unsigned char label) const {
    const Node& n = nodes_[static_cast<std::size_t>(node)];
    std::uint32_t lo = n.first_edge, hi = n.first_edge + n.num_edges;
    while (lo < hi) {  // binary search over the sorted labels
      const std::uint32_t mid = (lo + hi) / 2;
      if (labels_[mid] < label) {
        lo = mid + 1;
      } else {
        hi = mid;
      }
    }
    return lo < n.first_edge + n.num_edges && labels_[lo] == label ? targets_[lo] : kNone;
  }

  /// The value stored at `node` (a key ends there), or kNone.
  std::int32_t value(std::int32_t node) const { return nodes_[static_cast<std::size_t>(node)].value; }

  /// The value of `key`, if it is a key.
  std::optional<std::int32_t> find(std::string_view key) const;

  /// Byte length of the longest key that is a prefix of `text` (0 when none).
  std::size_t longest_prefix(std::string_view text) const;

 private:
  struct Node {
    std::int32_t value = kNone;
    std::uint32_t first_edge = 0;
    std::uint32_t num_edges = 0;
  };
  std::vector<Node> nodes_;
  std::vector<unsigned char> labels_;  // edges, grouped by parent, sorted by label within a group
  std::vector<std::int32_t> targets_;
  std::size_t num_keys_ = 0;
};

}  // namespace grpo::text::detail
