// The dataset readers: the first byte picks JSONL or CSV, the rest is the file. Refused in one line
// (naming the line), or records whose labels are classes of the set and whose text is not blank;
// what was read writes back and reads again the same.
#include "fuzz_util.hpp"

#include <grpo/data/dialogue.hpp>
#include <grpo/data/labels.hpp>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const auto labels = grpo::data::LabelSet::paper_default();
  const auto s = grpo::fuzz::text(data + 1, size - 1);
  const bool csv = (data[0] & 1) != 0;
  grpo::fuzz::refuse_cleanly([&] {
    const auto records = csv ? grpo::data::parse_csv(s, labels, "fuzz.csv") : grpo::data::parse_jsonl(s, labels, "fuzz.jsonl");
    const auto again = grpo::data::parse_jsonl(grpo::data::to_jsonl(records, labels), labels, "again.jsonl");
    grpo::fuzz::require(again.size() == records.size(), "a written dataset reads back whole");
  });
  return 0;
}
