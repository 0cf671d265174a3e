// The state-directory loader: a state directory made from the input (split at 0x00 bytes into
// CURRENT, learner.json of checkpoint 1, log.jsonl, and names of further directories) is opened
// as the online loop opens it. Every file is refused in one line or read; the checkpoint store
// never proposes a directory that is not a checkpoint, never numbers a new one at or below an
// existing one; opening the log only ever cuts a torn tail, and what stays reads as JSON objects.
#include "fuzz_util.hpp"

#include "online/learner_state.hpp"

#include <grpo/online/checkpoint_store.hpp>
#include <grpo/online/interaction_log.hpp>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <vector>

namespace fs = std::filesystem;

namespace {

void write(const fs::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary) << bytes;
}

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

fs::path scratch() {
  static const fs::path dir = fs::temp_directory_path() / ("grpo-fuzz-state-" + std::to_string(::getpid()));
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::vector<std::string> parts(1);
  for (std::size_t i = 0; i < size; ++i) {
    if (data[i] == 0 && parts.size() < 16) parts.emplace_back();
    else parts.back() += static_cast<char>(data[i]);
  }
  parts.resize(std::max<std::size_t>(parts.size(), 3));
  const auto dir = scratch();
  fs::remove_all(dir);
  fs::create_directories(dir / "checkpoint-000001");
  write(dir / "CURRENT", parts[0]);
  write(dir / "checkpoint-000001" / "learner.json", parts[1]);
  write(dir / "log.jsonl", parts[2]);
  for (std::size_t i = 3; i < parts.size(); ++i) {  // more directories, with names from the input
    std::string name;
    for (char c : parts[i])
      if ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-') name += c;
    if (!name.empty() && name.size() < 40) fs::create_directories(dir / name);
  }

  grpo::fuzz::refuse_cleanly([&] {
    grpo::online::CheckpointStore store(dir.string());
    const auto current = store.current();
    const auto next = store.next_number();
    grpo::fuzz::require(next > current, "the next checkpoint is numbered above the current one");
    for (const auto& e : store.candidates()) {
      grpo::fuzz::require(e.number >= 1 && fs::path(e.path).filename() == grpo::online::CheckpointStore::dir_name(e.number),
                          "a candidate is a checkpoint directory");
      grpo::fuzz::require(fs::is_directory(e.path), "a candidate exists");
      grpo::fuzz::require(next > e.number, "the next checkpoint is numbered above every candidate");
      grpo::fuzz::require(current == 0 || e.number <= current, "no leftover above CURRENT is a candidate");
    }
  });
  grpo::fuzz::refuse_cleanly([&] {
    const auto s = grpo::online::detail::LearnerState::parse(parts[1], "learner.json");
    const auto again = grpo::online::detail::LearnerState::parse(s.to_json(), "again.json");
    grpo::fuzz::require(again.applied == s.applied && again.rng_hex == s.rng_hex && again.next_seq == s.next_seq,
                        "learner.json round-trips");
  });
  grpo::fuzz::refuse_cleanly([&] {
    const auto before = read(dir / "log.jsonl");
    {
      grpo::online::InteractionLog log((dir / "log.jsonl").string());
      for (const auto& r : log.existing_records()) grpo::fuzz::require(r.is_object(), "a log record is an object");
    }
    const auto after = read(dir / "log.jsonl");
    grpo::fuzz::require(before.compare(0, after.size(), after) == 0, "opening the log only cuts its tail");
    for (const auto& r : grpo::online::read_log((dir / "log.jsonl").string()))
      grpo::fuzz::require(r.is_object(), "a repaired log reads whole");
  });
  return 0;
}
