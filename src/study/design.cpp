#include "grpo/study/design.hpp"

#include <map>
#include <stdexcept>
#include <utility>

namespace grpo::study {
namespace {

void check_conditions(const char* where, int conditions) {
  if (conditions < 2)
    throw std::invalid_argument(std::string(where) + ": a study needs at least 2 conditions, got " +
                                std::to_string(conditions));
}

std::string times(std::size_t k) {
  if (k == 0) return "never";
  if (k == 1) return "once";
  if (k == 2) return "twice";
  return std::to_string(k) + " times";
}

// "1-4", or "5" for a single sequence (1-based, inclusive).
std::string range(std::size_t first, std::size_t last) {
  return first == last ? std::to_string(first) : std::to_string(first) + "-" + std::to_string(last);
}

}  // namespace

std::vector<std::vector<int>> williams_design(int conditions) {
  check_conditions("williams_design", conditions);
  const int n = conditions;
  std::vector<int> first(static_cast<std::size_t>(n));
  // 0, 1, n-1, 2, n-2, ...: the differences between neighbours are 1, -2, 3, -4, ... (mod n), all
  // different, which is what balances the carry-over for even n.
  for (int j = 1; j < n; ++j) first[static_cast<std::size_t>(j)] = j % 2 == 1 ? (j + 1) / 2 : n - j / 2;
  std::vector<std::vector<int>> rows;
  rows.reserve(static_cast<std::size_t>(n % 2 == 1 ? 2 * n : n));  // the mirror rows copy rows of the same vector
  for (int i = 0; i < n; ++i) {
    std::vector<int> row;
    row.reserve(first.size());
    for (const int c : first) row.push_back((c + i) % n);
    rows.push_back(std::move(row));
  }
  if (n % 2 == 1)
    for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
      std::vector<int> mirror(rows[i].rbegin(), rows[i].rend());
      rows.push_back(std::move(mirror));
    }
  return rows;
}

DesignPlan assign_orders(const std::vector<std::string>& participants, int conditions) {
  check_conditions("assign_orders", conditions);
  if (participants.empty()) throw std::invalid_argument("assign_orders: no participants");
  std::map<std::string, std::size_t> seen;
  for (std::size_t i = 0; i < participants.size(); ++i) {
    const auto& id = participants[i];
    if (id.empty()) throw std::invalid_argument("assign_orders: participant " + std::to_string(i + 1) + " has an empty id");
    const auto [it, inserted] = seen.emplace(id, i);
    if (!inserted)
      throw std::invalid_argument("assign_orders: duplicate participant id \"" + id + "\" (participants " +
                                  std::to_string(it->second + 1) + " and " + std::to_string(i + 1) + ")");
  }

  const auto rows = williams_design(conditions);
  DesignPlan plan;
  plan.sequences = rows.size();
  std::vector<std::vector<std::size_t>> at_position(static_cast<std::size_t>(conditions),
                                                    std::vector<std::size_t>(static_cast<std::size_t>(conditions)));
  for (std::size_t i = 0; i < participants.size(); ++i) {
    const std::size_t s = i % rows.size();
    plan.assignments.push_back({participants[i], rows[s], static_cast<int>(s)});
    for (std::size_t p = 0; p < rows[s].size(); ++p) at_position[static_cast<std::size_t>(rows[s][p])][p]++;
  }

  const std::size_t n = participants.size(), q = n / rows.size(), r = n % rows.size();
  plan.balanced = r == 0;
  if (!plan.balanced) {
    std::string text = std::to_string(n) + (n == 1 ? " participant over " : " participants over ") + std::to_string(rows.size()) +
                       " sequences: sequence" + (r > 1 ? "s " : " ") + range(1, r) + " used " + times(q + 1) + ", " +
                       range(r + 1, rows.size()) + " " + times(q) + "; position counts per condition: ";
    for (std::size_t c = 0; c < at_position.size(); ++c) {
      if (c) text += ", ";
      text += std::to_string(c) + ": ";
      for (std::size_t p = 0; p < at_position[c].size(); ++p) text += (p ? "/" : "") + std::to_string(at_position[c][p]);
    }
    text += " (times at positions ";
    for (int p = 1; p <= conditions; ++p) text += (p > 1 ? "/" : "") + std::to_string(p);
    plan.imbalance = text + ")";
  }
  return plan;
}

std::string blind_label(int position) {
  if (position < 0) throw std::invalid_argument("blind_label: position must be at least 0, got " + std::to_string(position));
  // Spreadsheet columns: A..Z, AA..AZ, BA, ...
  std::string letters;
  for (long long k = position; k >= 0; k = k / 26 - 1) letters.insert(letters.begin(), static_cast<char>('A' + k % 26));
  return "robot " + letters;
}

}  // namespace grpo::study
