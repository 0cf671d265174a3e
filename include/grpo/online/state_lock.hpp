#pragma once
/// \file
/// One writer per online state directory (torch-free).
///
/// A `StateLock` holds an exclusive lock on `STATE/LOCK` (flock) for its lifetime and writes who
/// holds it there: `{"pid": 4242, "command": "grpo online --state s ...", "since": "2026-12-20T20:41:03Z"}`.
/// A second opener, in this process or another, is refused at once with a one-line error that
/// names the holder. The kernel releases the lock when the holder's process ends however it ends
/// (a SIGKILL included), so a dead holder's lock is never stale: the next opener takes it and
/// overwrites the record. The descriptor is close-on-exec: a child process started by the holder
/// (espeak-ng, a reply command) does not keep the lock after the holder is gone.
///
///     grpo::online::StateLock lock("state");   // throws: "state state is in use by PID 4242 (grpo online ...) since ..."
///
/// EmotionManager takes one on its state directory (unless it only evaluates, OnlineOptions::no_update),
/// so two `grpo online`, a `grpo serve` user and a `grpo-robot` on the same state cannot both write it.

#include <string>

namespace grpo::online {

class StateLock {
 public:
  /// Locks `dir` (which must exist). Throws std::runtime_error naming the directory and the holder
  /// when it is locked, or naming the file when it cannot be opened.
  explicit StateLock(const std::string& dir);
  ~StateLock();
  StateLock(const StateLock&) = delete;
  StateLock& operator=(const StateLock&) = delete;

  /// STATE/LOCK.
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

}  // namespace grpo::online
