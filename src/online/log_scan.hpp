#pragma once
// Private, torch-free: what an online state's interaction log says when the state is opened (the
// counts of every session, where the turn numbers go on, which answered turns a checkpoint has not
// applied yet). The manager rebuilds those turns (online/turn.hpp) into its buffer and replay memory.

#include "grpo/online/emotion_manager.hpp"
#include "grpo/online/log_records.hpp"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace grpo::online::detail {

/// A turn's key across sessions ("s3/ID"), as the log and a checkpoint's applied list name it.
std::string turn_key(std::int64_t session, const std::string& id);

struct LogScan {
  Counts counts;                 ///< every session's; answers whose turn record was lost counted out
  std::int64_t orphans = 0;      ///< those answers (lost with their turn in a crash, never acknowledged)
  std::int64_t max_session = 0;  ///< the highest session of the log, at least the learner's
  std::int64_t next_seq = 0;     ///< one past the highest turn number
  std::map<std::string, TurnRecord> turns;  ///< turn key -> its "turn" record
  /// Answers of learning sessions (evaluations never teach), in log order, except those of turns a
  /// discarded update dropped: (turn key, approved).
  /// `unapplied`: not applied by the checkpoint, with their turn record: back into the buffer.
  /// `applied`: applied by the checkpoint: what the replay memory is rebuilt from.
  std::vector<std::pair<std::string, bool>> unapplied, applied;
};

/// Reads a log's records (InteractionLog::existing_records()) against the checkpoint's applied turn
/// keys and the session that wrote it (0 without a checkpoint). Throws std::runtime_error naming
/// `source` (the log's path) and the record for a log record with a field missing or mistyped.
LogScan scan_log(const std::vector<nlohmann::json>& records, const std::vector<std::string>& applied,
                 std::int64_t learner_session, const std::string& source);

}  // namespace grpo::online::detail
