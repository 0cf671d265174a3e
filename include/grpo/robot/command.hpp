#pragma once
/// \file
/// Runs an external command with a deadline (torch-free): how the robot pipeline calls a reply
/// model (ChildLM), a GRED model and espeak-ng.
///
///     grpo::robot::CommandOptions o;
///     o.what = "reply command";
///     std::string line = grpo::robot::run_command({"childlm-reply"}, "Look, a dog!", o);
///     o.output = grpo::robot::CommandOutput::kAll;  // every byte it prints (a WAV file, ...)
///     std::string wav = grpo::robot::run_command({"espeak-ng", "--stdout"}, "yay!", o);
///
/// The command runs in its own process group with `input` plus a newline on its standard input
/// (at most 4 KB, newlines inside turned into spaces), standard error inherited.
/// - kFirstLine: the first line it prints is the result, whatever it does afterwards (it gets
///   200 ms to exit, then it is killed with everything it started). It fails when it cannot start
///   ("cannot start: No such file or directory"), exits or is killed before printing a line, or prints none within the deadline.
/// - kAll: everything it prints until it closes its output; it fails when it exits non-zero, is
///   killed, prints nothing or more than max_output, or is not done within the deadline.
/// Failures throw std::runtime_error, one line naming the command:
/// "reply command 'childlm-reply': no reply within 10000 ms".

#include <cstddef>
#include <string>
#include <vector>

namespace grpo::robot {

enum class CommandOutput {
  kFirstLine,  ///< the first line printed (without its newline); the command may go on printing
  kAll,        ///< everything printed until it closes its output; it must exit with status 0
};

struct CommandOptions {
  int timeout_ms = 10000;                          ///< for starting, answering and exiting
  CommandOutput output = CommandOutput::kFirstLine;
  std::size_t max_output = 64 * 1024 * 1024;        ///< kAll: more is an error
  std::string what = "command";                     ///< how errors name it
};

std::string run_command(const std::vector<std::string>& argv, const std::string& input,
                        const CommandOptions& options = CommandOptions());

}  // namespace grpo::robot
