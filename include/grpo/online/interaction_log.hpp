#pragma once
/// \file
/// The append-only interaction log of an online session (torch-free): one JSON object per line,
/// UTF-8, each line ending in '\n'.
///
///     {"approved":true,"emotion":"Joy/Hope","id":"s1-t1","rewards":[3.0,2.0,0.0,2.0],"session":1,"type":"feedback","v":2}
///
/// What the records say is grpo/online/log_records.hpp's (the typed records EmotionManager writes
/// and readers parse); this module only guarantees the line structure. Every
/// append is one write(2) of the whole line on an O_APPEND descriptor, so a record is either in the
/// file whole or (after a crash in the middle of a write, which only a full disk or a power loss can
/// cause) a torn last line without its '\n'. Opening a log repairs that: the torn tail is cut off.
/// A power cut can also leave zeros where appended data never reached the disk (the file's size
/// did), torn records before them: a line with a NUL byte, which append() never writes (it escapes
/// every control character), is such debris; a whole record after its last NUL is kept, the rest
/// of the line is skipped, and debris_lines() counts them. Any other malformed line before the
/// last is not a crash artefact but damage, and is an error that leaves the file as it is. Blank
/// lines are skipped, never an error.
///
/// Appends reach the operating system before append() returns, so they survive a kill of the
/// process. sync_through() makes them survive a power loss too (fdatasync): the records the caller
/// acknowledges to a person (their answers) are synced before the acknowledgement, and records
/// appended together share one sync (a sync covers everything appended before it, so a second call
/// for an earlier position returns at once). A failed sync is not retried: after it the kernel may
/// have dropped the unsynced pages, so the log refuses every later record (restart to recover from
/// what is on disk; the lesson of PostgreSQL's "fsyncgate").
///
/// Example:
///
///     grpo::online::InteractionLog log("state/log.jsonl");
///     for (const auto& r : log.existing_records()) replay(r);  // what earlier sessions wrote
///     log.append(grpo::online::to_json(turn_record));                  // grpo/online/log_records.hpp
///     const auto at = log.append(grpo::online::to_json(feedback_record));
///     log.sync_through(at);  // on disk now: acknowledge the answer

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace grpo::online {

class InteractionLog {
 public:
  /// Opens `path` for appending, creating it (and its parent directories) when missing. A torn last
  /// line (no trailing '\n', or a last line that is not a JSON object) is cut off: the file is
  /// truncated to the end of the last complete line; repaired_bytes() tells how many bytes were
  /// removed. A malformed line that is not the last one is an error "PATH:LINE: not a JSON object
  /// (...)" and nothing is changed. Throws std::runtime_error naming the path.
  explicit InteractionLog(const std::string& path);
  /// Closes the file.
  ~InteractionLog();
  InteractionLog(const InteractionLog&) = delete;
  InteractionLog& operator=(const InteractionLog&) = delete;

  /// Appends one record (a JSON object; anything else throws std::invalid_argument) as a single
  /// line with one write(2) call (repeated only for a partial write or EINTR). Strings that are not
  /// valid UTF-8 are written with U+FFFD for the bad bytes, so bad bytes never make it throw.
  /// Thread-safe. Throws std::runtime_error naming the path when the write fails; a partly written
  /// line is then cut off again, so the log stays well-formed. Returns the log's size in bytes
  /// after this record: the position to pass to sync_through().
  std::uint64_t append(const nlohmann::json& record);
  /// Returns once every record up to byte `position` is on disk (fdatasync), syncing unless an
  /// earlier sync covered it; concurrent callers share one sync. Thread-safe, also beside append().
  /// Throws std::runtime_error naming the path when the sync fails; the log then refuses appends.
  void sync_through(std::uint64_t position);
  /// sync_through() the end of everything appended so far.
  void sync();
  /// Syncs (fdatasync calls) done so far: how many times records were made durable.
  std::uint64_t syncs() const;
  /// Bytes cut off when the log was opened (0 when it was intact).
  std::size_t repaired_bytes() const { return repaired_bytes_; }
  /// Lines of crash debris (NUL bytes) skipped when the log was opened.
  std::size_t debris_lines() const { return debris_lines_; }
  const std::string& path() const { return path_; }
  /// Every complete record of the log as it was when opened (later appends are not included); see
  /// read_log().
  const std::vector<nlohmann::json>& existing_records() const { return existing_; }

 private:
  std::string path_;
  int fd_ = -1;
  std::string broken_;          // why appends are refused: a write that could not be rolled back, a failed sync
  std::uint64_t end_ = 0;       // bytes in the file (complete records only)
  std::uint64_t synced_ = 0;    // bytes known to be on disk
  std::uint64_t syncs_ = 0;
  bool syncing_ = false;        // a sync is running (outside the mutex, so that appends go on)
  std::size_t repaired_bytes_ = 0;
  std::size_t debris_lines_ = 0;
  std::vector<nlohmann::json> existing_;
  mutable std::mutex mutex_;
  std::condition_variable synced_cv_;
};

/// Reads a log without changing it: every complete line as a JSON object, blank lines and crash
/// debris skipped as above; a torn last line (no '\n', or not a JSON object) is ignored; a malformed line before the last is
/// an error "PATH:LINE: not a JSON object (...)". A missing file is an empty log.
std::vector<nlohmann::json> read_log(const std::string& path);

}  // namespace grpo::online
