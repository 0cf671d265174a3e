// One line of `grpo online`'s JSONL protocol: refused with a one-line ProtocolError, or a request
// whose fields keep their promises (a turn has a non-blank, trimmed utterance; feedback an id).
#include "fuzz_util.hpp"

#include <grpo/online/protocol.hpp>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto line = grpo::fuzz::text(data, size);
  grpo::fuzz::refuse_cleanly([&] {
    const auto r = grpo::online::parse_request(line);
    if (r.type == grpo::online::RequestType::kTurn) {
      grpo::fuzz::require(!r.human.empty(), "a turn has an utterance");
      grpo::fuzz::require(r.human.find_first_not_of(" \t\r\n") == 0, "the utterance is trimmed");
      grpo::fuzz::require(r.has_robot == !r.robot.empty(), "has_robot says whether there is a reply");
    }
    if (r.type == grpo::online::RequestType::kFeedback) grpo::fuzz::require(!r.id.empty(), "feedback names its turn");
  });
  grpo::fuzz::refuse_cleanly([&] { (void)grpo::online::parse_answer(line); });
  return 0;
}
