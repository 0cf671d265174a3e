#include "online/log_scan.hpp"

#include <algorithm>
#include <unordered_set>

namespace grpo::online::detail {

std::string turn_key(std::int64_t session, const std::string& id) { return "s" + std::to_string(session) + "/" + id; }

LogScan scan_log(const std::vector<nlohmann::json>& records, const std::vector<std::string>& applied,
                 std::int64_t learner_session) {
  LogScan out;
  const std::unordered_set<std::string> applied_set(applied.begin(), applied.end());
  std::unordered_set<std::string> discarded;
  std::vector<std::pair<std::string, bool>> learning;  // answers of learning sessions (log order)
  std::vector<std::pair<std::string, bool>> every;     // and of evaluations too
  out.max_session = learner_session;
  std::int64_t max_seq = -1;
  for (const auto& r : records) {
    const auto type = r.value("type", "");
    const auto s = r.value("session", std::int64_t{0});
    out.max_session = std::max(out.max_session, s);
    if (type == "turn") {
      out.counts.turns++;
      max_seq = std::max(max_seq, r.value("seq", std::int64_t{-1}));
      out.turns[turn_key(s, r.value("id", ""))] = r;
    } else if (type == "feedback") {
      const auto key = turn_key(s, r.value("id", ""));
      const bool approved = r.value("approved", false);
      out.counts.answered++;
      if (approved) out.counts.approved++;
      every.emplace_back(key, approved);
      if (!r.value("no_update", false)) learning.emplace_back(key, approved);
    } else if (type == "update" && r.value("discarded", false)) {
      for (const auto& k : r.value("turn_keys", std::vector<std::string>{})) discarded.insert(k);
    }
  }
  out.next_seq = max_seq + 1;
  // A power cut can keep an answer's record and lose its turn's (neither was synced, so the answer
  // was never acknowledged): nothing to learn from, and not counted as answered.
  for (const auto& [key, approved] : every) {
    if (out.turns.count(key) || applied_set.count(key) || discarded.count(key)) continue;
    ++out.orphans;
    out.counts.answered--;
    if (approved) out.counts.approved--;
  }
  for (const auto& answer : learning) {
    if (discarded.count(answer.first)) continue;
    if (applied_set.count(answer.first))
      out.applied.push_back(answer);
    else if (out.turns.count(answer.first))
      out.unapplied.push_back(answer);
  }
  return out;
}

}  // namespace grpo::online::detail
