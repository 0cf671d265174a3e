#pragma once
// Private: one manager's book of its dialogue. Which turn ids this session has used, the decided
// turns that wait for their answer (at most the feedback window of turns back), the answered ones
// that wait for an update, and the counts of turns, answers and approvals. No lock of its own:
// the manager's dialogue mutex guards it.
//
//     assign_ids -> (log the turn) -> add_decided -> waiting(id) -> (log the answer) -> take_answered
//         -> buffer -> take_buffered (an update)

#include "grpo/online/emotion_manager.hpp"  // Counts
#include "online/turn.hpp"

#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

namespace grpo::online::detail {

class DialogueBook {
 public:
  explicit DialogueBook(std::int64_t feedback_window) : feedback_window_(feedback_window) {}

  /// Where a reopened state goes on: the next turn's sequence number and the counts of every
  /// session before this one.
  void resume(std::int64_t next_seq, const Counts& all_sessions);

  /// Gives every turn without an id the next free "s<session>-t<n>". Throws
  /// OnlineError(duplicate_id) when a given id was used in this session or twice in `turns`.
  void assign_ids(std::vector<PreparedTurn>& turns, std::int64_t session);
  /// Throws OnlineError(duplicate_id) when `id` was used in this session.
  void check_unused(const std::string& id) const;
  /// The sequence number the next decided turn gets.
  std::int64_t next_seq() const { return next_seq_; }
  /// A decided turn (its seq next_seq(), its record written) now waits for its answer; turns
  /// decided feedback_window turns before it expire.
  void add_decided(Turn turn);

  /// The turn that waits for the answer to `id`. Throws OnlineError already_answered, expired or
  /// unknown_turn.
  const Turn& waiting(const std::string& id) const;
  /// The waiting turn `id` (waiting() found it) with its answer, counted, out of the book.
  Turn take_answered(const std::string& id, bool approved);

  /// An answered turn that waits for an update (in answer order).
  void buffer(Turn turn) { buffer_.push_back(std::move(turn)); }
  /// The oldest `count` buffered turns (at most as many as there are), out of the buffer.
  std::vector<Turn> take_buffered(std::size_t count);

  std::size_t buffered() const { return buffer_.size(); }
  std::size_t pending() const { return pending_.size(); }
  const Counts& session_counts() const { return session_counts_; }
  const Counts& all_counts() const { return all_counts_; }

 private:
  std::int64_t feedback_window_;
  std::unordered_map<std::string, Turn> pending_;                   // id -> decided, not answered
  std::deque<std::pair<std::int64_t, std::string>> pending_order_;  // (seq, id), oldest first
  std::unordered_set<std::string> seen_ids_, expired_ids_, answered_ids_;
  std::deque<Turn> buffer_;  // answered, not applied yet
  std::int64_t next_seq_ = 0, assigned_ = 0;
  Counts session_counts_, all_counts_;
};

}  // namespace grpo::online::detail
