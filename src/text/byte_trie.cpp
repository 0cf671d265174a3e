#include "text/byte_trie.hpp"

#include <algorithm>
#include <stdexcept>

#include "text/utf8.hpp"

namespace grpo::text::detail {

ByteTrie::ByteTrie() : nodes_(1) {}

ByteTrie::ByteTrie(std::vector<std::pair<std::string, std::int32_t>> entries) : nodes_(1) {
  std::sort(entries.begin(), entries.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  for (std::size_t i = 0; i < entries.size(); ++i) {
    if (entries[i].first.empty()) throw std::invalid_argument("ByteTrie: empty key");
    if (entries[i].second < 0)
      throw std::invalid_argument("ByteTrie: negative value for key '" + escape_bytes(entries[i].first) + "'");
    if (i > 0 && entries[i].first == entries[i - 1].first)
      throw std::invalid_argument("ByteTrie: duplicate key '" + escape_bytes(entries[i].first) + "'");
  }
  num_keys_ = entries.size();

  // Breadth-first construction over ranges of the sorted keys: every key in [lo, hi) shares its
  // first `depth` bytes, so one node's children are created (and their edges stored) together.
  struct Range {
    std::size_t lo, hi, depth;
    std::int32_t node;
  };
  std::vector<Range> queue{{0, entries.size(), 0, kRoot}};
  for (std::size_t q = 0; q < queue.size(); ++q) {
    Range r = queue[q];
    if (r.lo < r.hi && entries[r.lo].first.size() == r.depth) {
      nodes_[static_cast<std::size_t>(r.node)].value = entries[r.lo].second;
      ++r.lo;
    }
    nodes_[static_cast<std::size_t>(r.node)].first_edge = static_cast<std::uint32_t>(labels_.size());
    std::uint32_t count = 0;
    for (std::size_t i = r.lo; i < r.hi;) {
      const auto label = static_cast<unsigned char>(entries[i].first[r.depth]);
      std::size_t j = i;
      while (j < r.hi && static_cast<unsigned char>(entries[j].first[r.depth]) == label) ++j;
      const auto child = static_cast<std::int32_t>(nodes_.size());
      nodes_.emplace_back();
      labels_.push_back(label);
      targets_.push_back(child);
      queue.push_back({i, j, r.depth + 1, child});
      ++count;
      i = j;
    }
    nodes_[static_cast<std::size_t>(r.node)].num_edges = count;
  }
}

std::optional<std::int32_t> ByteTrie::find(std::string_view key) const {
  if (key.empty()) return std::nullopt;
  std::int32_t node = kRoot;
  for (char c : key) {
    node = child(node, static_cast<unsigned char>(c));
    if (node == kNone) return std::nullopt;
  }
  const std::int32_t v = value(node);
  if (v == kNone) return std::nullopt;
  return v;
}

std::size_t ByteTrie::longest_prefix(std::string_view text) const {
  std::size_t best = 0;
  std::int32_t node = kRoot;
  for (std::size_t i = 0; i < text.size(); ++i) {
    node = child(node, static_cast<unsigned char>(text[i]));
    if (node == kNone) break;
    if (value(node) != kNone) best = i + 1;
  }
  return best;
}

}  // namespace grpo::text::detail
