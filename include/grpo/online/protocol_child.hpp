#pragma once
/// \file
/// A program that speaks the JSONL protocol (docs/protocol.md), usually `grpo online --mode jsonl`,
/// run as a child process on two pipes: one JSON object per line each way. It is how `grpo tutor`,
/// `grpo bench` and `grpo load` drive the online loop exactly as a robot stack would, and what a
/// robot stack that wants a process boundary instead of linking the manager can use (torch-free).
///
/// Example:
///
///     grpo::online::ProtocolChild online({"/usr/bin/grpo", "online", "--mode", "jsonl",
///                                         "--policy", "models/default/policy", "--state", "state"});
///     online.send({{"type", "turn"}, {"id", "t1"}, {"human", "Look, a rainbow!"}});
///     const auto decision = online.receive(/*timeout_ms=*/5000);   // {"type":"decision",...}
///     online.close_input();                                         // end of the dialogue
///     const int status = online.wait();                             // 0: it saved and ended
///
/// Errors are std::runtime_error with one line naming the program and its pid. A child that stops
/// reading makes send() throw; it never raises SIGPIPE in the caller.

#include <nlohmann/json.hpp>

#include <sys/types.h>

#include <cstdio>
#include <string>
#include <vector>

namespace grpo::online {

class ProtocolChild {
 public:
  /// Starts argv[0] (a path, not looked up in PATH) with these arguments, its stdin and stdout on
  /// pipes and its stderr the caller's. Throws when it cannot be started (the reason from exec:
  /// "No such file or directory", ...).
  explicit ProtocolChild(const std::vector<std::string>& argv);
  /// Closes its input, then waits for it to end (kill() first to not wait).
  ~ProtocolChild();
  ProtocolChild(const ProtocolChild&) = delete;
  ProtocolChild& operator=(const ProtocolChild&) = delete;

  /// Writes one line; throws when the child no longer reads (it ended or closed its stdin).
  void send(const nlohmann::json& message);
  /// The next line as JSON. Throws when the child closed its output, when the line is not JSON
  /// (naming its start), or, with timeout_ms > 0, when no whole line came for that long: then the
  /// child is killed, so that nothing waits for it.
  nlohmann::json receive(int timeout_ms = 0);
  /// Ends its input (the protocol's end of dialogue); idempotent.
  void close_input();
  /// Waits for it to end: its exit status, or 128 + the signal that ended it.
  int wait();
  /// SIGKILL; wait() or the destructor then reaps it.
  void kill();
  pid_t pid() const { return pid_; }

 private:
  std::string who() const;

  std::string program_;
  pid_t pid_ = -1;
  int in_ = -1;   // the child's stdin
  int out_ = -1;  // the child's stdout
  std::string buffer_;  // read from out_, not yet returned
};

}  // namespace grpo::online
