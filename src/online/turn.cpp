#include "online/turn.hpp"

#include "detail/text_util.hpp"

#include <ATen/ATen.h>

#include <algorithm>
#include <stdexcept>

namespace grpo::online::detail {

TurnText turn_text(const std::string& human, const std::optional<std::string>& robot) {
  using grpo::detail::copy_trimmed;
  TurnText t;
  t.human = copy_trimmed(human);
  if (t.human.empty()) throw OnlineError("empty_utterance", "the human utterance is empty");
  if (robot && !copy_trimmed(*robot).empty()) t.robot = copy_trimmed(*robot);
  t.text = t.robot ? "HUMAN: " + t.human + " ROBOT: " + *t.robot : "HUMAN: " + t.human + " ROBOT:";
  return t;
}

std::vector<std::string> texts_of(const std::vector<PreparedTurn>& turns) {
  std::vector<std::string> texts;
  for (const auto& t : turns) texts.push_back(t.text);
  return texts;
}

FrozenBatch rows_of(const FrozenBatch& all, std::int64_t begin, std::int64_t count) {
  if (begin == 0 && count == all.hidden.size(0)) return all;
  FrozenBatch out;
  out.lengths.assign(all.lengths.begin() + begin, all.lengths.begin() + begin + count);
  out.truncated.assign(all.truncated.begin() + begin, all.truncated.begin() + begin + count);
  const auto longest = *std::max_element(out.lengths.begin(), out.lengths.end());
  out.hidden = all.hidden.slice(0, begin, begin + count).slice(1, 0, longest).clone();
  out.mask = all.mask.slice(0, begin, begin + count).slice(1, 0, longest).clone();
  return out;
}

Turn turn_from_record(const TurnRecord& r, const std::string& key, bool approved, std::int64_t num_classes,
                      std::int64_t group_size, const std::function<at::Tensor(const std::string&)>& frozen) {
  if (static_cast<std::int64_t>(r.logp.size()) != num_classes ||
      static_cast<std::int64_t>(r.candidate_ids.size()) != group_size)
    throw std::runtime_error("its candidates or probabilities do not fit this policy");
  if (r.shown < 0 || r.shown >= group_size) throw std::runtime_error("its shown candidate is not one of its candidates");
  if (r.text.empty()) throw std::runtime_error("it has no text");
  Turn t;
  t.id = r.id;
  t.session = r.session;
  t.key = key;
  t.seq = r.seq.value_or(0);
  t.candidates = r.candidate_ids;
  t.shown = r.shown;
  t.logp_old = at::tensor(r.logp, at::kDouble).to(at::kFloat);
  t.approved = approved;
  t.hidden = frozen(r.text);
  return t;
}

}  // namespace grpo::online::detail
