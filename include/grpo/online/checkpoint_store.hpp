#pragma once
/// \file
/// The numbered checkpoint directories of an online state directory (torch-free).
///
///     STATE/checkpoint-000005/...   files written by the caller (the previous checkpoint)
///     STATE/checkpoint-000006/...   files written by the caller (the current checkpoint)
///     STATE/CURRENT                 "checkpoint-000006\n"
///     STATE/log.jsonl, ...          anything else: ignored, never removed
///
/// Saving is begin(n), writing the files into the returned directory, then commit(n). commit()
/// makes the files durable first and writes CURRENT last (a temporary file, fsync, rename, fsync
/// of the directory), so after a crash at any point CURRENT names a complete checkpoint or the
/// previous one. It keeps the two newest committed checkpoints, so that a current checkpoint that
/// turns out to be damaged still has a fallback: load_newest() tries them in order.
///
/// Only directories named exactly dir_name(n) for some n >= 1 ("checkpoint-" and at least six
/// digits, no extra leading zeros) are checkpoints; every other name is left alone. CURRENT holds
/// one such name and a '\n' (surrounding whitespace is tolerated when reading).
///
/// Example:
///
///     grpo::online::CheckpointStore store("state");
///     auto loaded = grpo::online::load_newest<Policy>(store, [](const auto& e) { return load_policy(e.path); });
///     for (const auto& why : loaded.failures) log_line(why);  // "checkpoint-000006: missing adapters.safetensors"
///     const std::int64_t n = store.next_number();
///     save_policy(policy, store.begin(n));
///     store.commit(n);

#include <cstdint>
#include <exception>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace grpo::online {

class CheckpointStore {
 public:
  /// One checkpoint directory.
  struct Entry {
    std::int64_t number = 0;
    std::string path;  ///< dir() / dir_name(number)
  };

  /// Uses (creating when missing, with its parents) the state directory `dir`. Throws
  /// std::runtime_error naming it when it cannot be created.
  explicit CheckpointStore(std::string dir);
  const std::string& dir() const { return dir_; }

  /// Creates a fresh, empty directory for checkpoint `number` and returns its path. A leftover of
  /// that number (from a crash before its commit) is removed first. Throws std::invalid_argument
  /// for a number below 1 or not above current() (that would destroy a committed checkpoint; use
  /// next_number()), std::runtime_error naming the path when the directory cannot be made.
  std::string begin(std::int64_t number);
  /// Makes checkpoint `number` the current one: fsyncs every regular file under its directory and
  /// the directories themselves, writes CURRENT atomically and durably, then removes every
  /// checkpoint directory except the new current one and the previous one (the one CURRENT named
  /// before; when that is unknown or missing, the newest directory numbered below `number`).
  /// Leftovers numbered higher are removed too. Removal is best effort (what stays is removed by
  /// a later commit). Committing the current number again only re-syncs. Throws
  /// std::invalid_argument for a number below current(), std::runtime_error naming the path when
  /// the directory is missing or a sync or write fails.
  void commit(std::int64_t number);

  /// The checkpoints to try when loading, best first: the one CURRENT names, then the other
  /// checkpoint directories numbered below it, newest first. Directories numbered above it
  /// (leftovers of a crash between begin and commit) are not candidates. Without a usable CURRENT
  /// (missing, malformed, or naming a missing directory) every checkpoint directory is a
  /// candidate, newest first. Empty when there are none.
  std::vector<Entry> candidates() const;
  /// The number CURRENT names, or 0 when it is missing or malformed.
  std::int64_t current() const;
  /// A number for the next begin(): one above every checkpoint directory and above current().
  std::int64_t next_number() const;

  /// The directory name of checkpoint `number` (>= 1, else std::invalid_argument):
  /// "checkpoint-000005", more digits when needed ("checkpoint-1234567").
  static std::string dir_name(std::int64_t number);

 private:
  std::vector<Entry> numbered() const;  // every checkpoint directory, newest first
  std::string path_of(std::int64_t number) const;

  std::string dir_;
};

/// The outcome of load_newest(): the value loaded from `entry`, and why each candidate before it
/// failed ("checkpoint-000006: <the loader's message>"). `value` is std::nullopt when every
/// candidate failed or there are none.
template <class T>
struct LoadAttempt {
  std::optional<T> value;
  CheckpointStore::Entry entry{};
  std::vector<std::string> failures;
};

/// Calls `load` on each of store.candidates() in order and returns the first value it returns
/// without throwing a std::exception (other exceptions propagate), with the failures before it.
template <class T>
LoadAttempt<T> load_newest(const CheckpointStore& store, const std::function<T(const CheckpointStore::Entry&)>& load) {
  LoadAttempt<T> attempt;
  for (const auto& entry : store.candidates()) {
    try {
      attempt.value.emplace(load(entry));
      attempt.entry = entry;
      return attempt;
    } catch (const std::exception& e) {
      attempt.failures.push_back(CheckpointStore::dir_name(entry.number) + ": " + e.what());
    }
  }
  return attempt;
}

}  // namespace grpo::online
