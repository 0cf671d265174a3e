#include "online/dialogue_book.hpp"

#include <algorithm>
#include <iterator>

namespace grpo::online::detail {
namespace {

OnlineError duplicate_id(const std::string& id) {
  return OnlineError("duplicate_id", "turn id '" + id + "' was already used in this session");
}

}  // namespace

void DialogueBook::resume(std::int64_t next_seq, const Counts& all_sessions) {
  next_seq_ = next_seq;
  all_counts_ = all_sessions;
}

void DialogueBook::assign_ids(std::vector<PreparedTurn>& turns, std::int64_t session) {
  std::unordered_set<std::string> given;
  for (const auto& p : turns) {
    if (p.id.empty()) continue;
    if (!given.insert(p.id).second) throw duplicate_id(p.id);
    check_unused(p.id);
  }
  for (auto& p : turns) {
    if (!p.id.empty()) continue;
    do p.id = "s" + std::to_string(session) + "-t" + std::to_string(++assigned_);
    while (seen_ids_.count(p.id) || given.count(p.id));
  }
}

void DialogueBook::check_unused(const std::string& id) const {
  if (seen_ids_.count(id)) throw duplicate_id(id);
}

void DialogueBook::add_decided(Turn turn) {
  next_seq_ = turn.seq + 1;
  seen_ids_.insert(turn.id);
  session_counts_.turns++;
  all_counts_.turns++;
  // Turns older than the feedback window lose their cached data.
  while (!pending_order_.empty() && pending_order_.front().first <= turn.seq - feedback_window_) {
    const auto old = std::move(pending_order_.front().second);
    pending_order_.pop_front();
    if (pending_.erase(old) > 0) expired_ids_.insert(old);
  }
  pending_order_.emplace_back(turn.seq, turn.id);
  auto id = turn.id;
  pending_.emplace(std::move(id), std::move(turn));
}

const Turn& DialogueBook::waiting(const std::string& id) const {
  const auto it = pending_.find(id);
  if (it != pending_.end()) return it->second;
  if (answered_ids_.count(id)) throw OnlineError("already_answered", "turn '" + id + "' already has its answer");
  if (expired_ids_.count(id))
    throw OnlineError("expired", "turn '" + id + "' is older than the feedback window (" + std::to_string(feedback_window_) +
                                     " turns); its data was dropped");
  throw OnlineError("unknown_turn", "no turn '" + id + "' in this session");
}

Turn DialogueBook::take_answered(const std::string& id, bool approved) {
  const auto it = pending_.find(id);
  Turn turn = std::move(it->second);
  pending_.erase(it);
  answered_ids_.insert(id);
  turn.approved = approved;
  for (Counts* c : {&session_counts_, &all_counts_}) {
    c->answered++;
    if (approved) c->approved++;
  }
  return turn;
}

std::vector<Turn> DialogueBook::take_buffered(std::size_t count) {
  const auto take = static_cast<std::ptrdiff_t>(std::min(count, buffer_.size()));
  std::vector<Turn> batch(std::make_move_iterator(buffer_.begin()), std::make_move_iterator(buffer_.begin() + take));
  buffer_.erase(buffer_.begin(), buffer_.begin() + take);
  return batch;
}

}  // namespace grpo::online::detail
