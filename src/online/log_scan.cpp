#include "online/log_scan.hpp"

#include <algorithm>
#include <type_traits>
#include <unordered_set>

namespace grpo::online::detail {

std::string turn_key(std::int64_t session, const std::string& id) { return "s" + std::to_string(session) + "/" + id; }

LogScan scan_log(const std::vector<nlohmann::json>& records, const std::vector<std::string>& applied,
                 std::int64_t learner_session, const std::string& source) {
  LogScan out;
  const std::unordered_set<std::string> applied_set(applied.begin(), applied.end());
  std::unordered_set<std::string> discarded;
  std::vector<std::pair<std::string, bool>> learning;  // answers of learning sessions (log order)
  std::vector<std::pair<std::string, bool>> every;     // and of evaluations too
  out.max_session = learner_session;
  std::int64_t max_seq = -1;
  for (std::size_t i = 0; i < records.size(); ++i) {
    const auto record = parse_log_record(records[i], source + " record " + std::to_string(i + 1));
    if (!record) continue;  // another tool's
    std::visit([&](const auto& r) { out.max_session = std::max(out.max_session, r.session); }, *record);
    if (const auto* t = std::get_if<TurnRecord>(&*record)) {
      out.counts.turns++;
      max_seq = std::max(max_seq, t->seq.value_or(-1));
      out.turns[turn_key(t->session, t->id)] = *t;
    } else if (const auto* f = std::get_if<FeedbackRecord>(&*record)) {
      const auto key = turn_key(f->session, f->id);
      out.counts.answered++;
      if (f->approved) out.counts.approved++;
      every.emplace_back(key, f->approved);
      if (!f->no_update) learning.emplace_back(key, f->approved);
    } else if (const auto* u = std::get_if<UpdateRecord>(&*record)) {
      if (u->discarded) discarded.insert(u->turn_keys.begin(), u->turn_keys.end());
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
