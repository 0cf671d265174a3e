#pragma once
/// \file
/// The append-only interaction log of an online session (torch-free): one JSON object per line,
/// UTF-8, each line ending in '\n'.
///
///     {"v":1,"type":"turn","id":"t1","human":"Should we draw a circle?","robot":"Yes!","emotion":"joy_hope"}
///     {"v":1,"type":"feedback","id":"t1","approved":true}
///
/// The records' fields are the caller's; this module only guarantees the line structure. Every
/// append is one write(2) of the whole line on an O_APPEND descriptor, so a record is either in the
/// file whole or (after a crash in the middle of a write, which only a full disk or a power loss can
/// cause) a torn last line without its '\n'. Opening a log repairs that: the torn tail is cut off.
/// A malformed line anywhere else is not a crash artefact but damage, and is an error that leaves
/// the file as it is. Blank lines are skipped, never an error.
///
/// Appends reach the operating system before append() returns, so they survive a kill of the
/// process; set_sync(true) also makes them survive a power loss (one fsync per record).
///
/// Example:
///
///     grpo::online::InteractionLog log("state/log.jsonl");
///     for (const auto& r : log.existing_records()) replay(r);  // what earlier sessions wrote
///     log.append({{"v", 1}, {"type", "turn"}, {"id", "t7"}, {"human", "Hello!"}});

#include <cstddef>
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
  /// line is then cut off again, so the log stays well-formed.
  void append(const nlohmann::json& record);
  /// Also fsync after every append (survives a power loss; off by default).
  void set_sync(bool sync);
  /// Bytes cut off when the log was opened (0 when it was intact).
  std::size_t repaired_bytes() const { return repaired_bytes_; }
  const std::string& path() const { return path_; }
  /// Every complete record of the log as it was when opened (later appends are not included); see
  /// read_log().
  const std::vector<nlohmann::json>& existing_records() const { return existing_; }

 private:
  std::string path_;
  int fd_ = -1;
  bool sync_ = false;
  bool broken_ = false;  // a failed write could not be rolled back; refuse further appends
  std::size_t repaired_bytes_ = 0;
  std::vector<nlohmann::json> existing_;
  std::mutex mutex_;
};

/// Reads a log without changing it: every complete line as a JSON object, blank lines skipped; a
/// torn last line (no '\n', or not a JSON object) is ignored; a malformed line before the last is
/// an error "PATH:LINE: not a JSON object (...)". A missing file is an empty log.
std::vector<nlohmann::json> read_log(const std::string& path);

}  // namespace grpo::online
