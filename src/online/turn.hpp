#pragma once
// Private: a dialogue turn inside the online engine, from its text to the input of an update.
//
//     TurnInput --turn_text--> TurnText --ids--> PreparedTurn --frozen layers--> FrozenBatch rows
//         --decision--> Turn (pending, then buffered with its answer, then applied and replayed)

#include "grpo/online/emotion_manager.hpp"
#include "online/log_scan.hpp"  // turn_key

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace grpo::online::detail {

/// A turn as the policy reads it: utterance and reply trimmed, an empty reply none.
struct TurnText {
  std::string human, text;  ///< text: "HUMAN: ... ROBOT: ..."
  std::optional<std::string> robot;
};
/// Throws OnlineError(empty_utterance) for an utterance that is empty once trimmed.
TurnText turn_text(const std::string& human, const std::optional<std::string>& robot);

/// A turn checked and given its id, waiting for its pass.
struct PreparedTurn : TurnText {
  std::string id;
};
std::vector<std::string> texts_of(const std::vector<PreparedTurn>& turns);

/// The frozen layers' output of a batch of turns, right-padded to the longest.
struct FrozenBatch {
  at::Tensor hidden;                  ///< [B, L, H]
  at::Tensor mask;                    ///< [B, L], 1 on each turn's own tokens
  std::vector<std::int64_t> lengths;  ///< tokens of each turn
  std::vector<bool> truncated;        ///< longer than the policy's max_length
};
/// The rows [begin, begin + count) of a batch, cut to their own longest turn (a copy: a kept turn
/// must not hold the whole batch alive).
FrozenBatch rows_of(const FrozenBatch& all, std::int64_t begin, std::int64_t count);

/// A decided turn: everything its update needs.
struct Turn {
  std::string id, key;
  std::int64_t session = 0, seq = 0;
  at::Tensor hidden;    ///< [L, H] output of the frozen layers
  at::Tensor logp_old;  ///< [K] sampling distribution at decision time (log)
  at::Tensor logp_ref;  ///< [K] the frozen reference's (log, at the sampling temperature), once an update computed it
  std::vector<std::int64_t> candidates;
  int shown = 0;
  bool approved = false;
};

/// An answered turn rebuilt from its "turn" log record, its frozen-layer output `frozen(text)` of
/// the record's text. Throws std::runtime_error when the record lacks what an update needs (text,
/// candidates, probabilities) or does not fit a policy of `num_classes` classes and groups of
/// `group_size`.
Turn turn_from_record(const TurnRecord& record, const std::string& key, bool approved, std::int64_t num_classes,
                      std::int64_t group_size, const std::function<at::Tensor(const std::string&)>& frozen);

}  // namespace grpo::online::detail
