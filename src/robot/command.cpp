#include "grpo/robot/command.hpp"

#include "grpo/io/child_process.hpp"

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <stdexcept>

namespace grpo::robot {

std::string run_command(const std::vector<std::string>& argv, const std::string& input, const CommandOptions& options) {
  if (argv.empty() || argv.front().empty()) throw std::invalid_argument(options.what + ": no command given");
  const std::string name = options.what + " '" + argv.front() + "'";
  io::ChildOptions start;
  start.pipe_stdin = start.pipe_stdout = true;
  start.own_process_group = true;  // a timeout kills what it started too
  io::Child child;
  try {
    child = io::start_child(argv, start);
  } catch (const io::ChildStartError& e) {
    throw std::runtime_error(name + ": cannot start: " + e.reason());
  }
  const pid_t pid = child.pid;
  // The input, one line of at most 4 KB: it fits the pipe at once, so the write never blocks. A
  // command that exits without reading it is no error of ours.
  std::string line = input.substr(0, 4095);
  for (auto& c : line)
    if (c == '\n' || c == '\r') c = ' ';
  io::write_all_without_sigpipe(child.stdin_fd, line + "\n");
  ::close(child.stdin_fd);
  const int out_fd = child.stdout_fd;

  const bool first_line = options.output == CommandOutput::kFirstLine;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(options.timeout_ms);
  const auto ms_left = [&] {
    return std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
  };
  std::string out;
  bool timed_out = false, too_long = false, closed = false;
  for (;;) {
    const auto left = ms_left();
    if (left <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{out_fd, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(left));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      timed_out = r == 0;
      break;
    }
    char buf[65536];
    const auto n = ::read(out_fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      closed = true;
      break;
    }
    out.append(buf, static_cast<std::size_t>(n));
    if (first_line && (out.find('\n') != std::string::npos || out.size() > 65536)) break;
    if (!first_line && out.size() > options.max_output) {
      too_long = true;
      break;
    }
  }
  ::close(out_fd);
  // Reaped within the deadline too: a command that printed its line gets 200 ms more to exit, then
  // it is killed (with what it started), so a command that lingers never holds up the caller.
  const bool got_line = first_line && out.find('\n') != std::string::npos;
  const auto reap_deadline = got_line ? std::min(deadline, std::chrono::steady_clock::now() + std::chrono::milliseconds(200)) : deadline;
  int status = 0;
  bool exited = false;
  while (!timed_out) {
    const pid_t w = ::waitpid(pid, &status, WNOHANG);
    if (w == pid || (w < 0 && errno != EINTR)) {
      exited = w == pid;
      break;
    }
    if (std::chrono::steady_clock::now() >= reap_deadline) break;
    ::usleep(2000);
  }
  if (!exited) {
    ::kill(-pid, SIGKILL);
    ::kill(pid, SIGKILL);
    status = io::wait_child(pid);
  }
  const auto failure = [&] { return name + ": " + io::describe_exit(status); };
  if (too_long) throw std::runtime_error(name + ": printed more than " + std::to_string(options.max_output) + " bytes");
  if (first_line) {
    const bool newline = out.find('\n') != std::string::npos;
    if (timed_out || (!exited && !newline))
      throw std::runtime_error(name + ": no reply within " + std::to_string(options.timeout_ms) + " ms");
    if (!newline && io::exit_code(status) != 0) throw std::runtime_error(failure());
    return out.substr(0, out.find('\n'));
  }
  if (timed_out || !exited || !closed)
    throw std::runtime_error(name + ": not done within " + std::to_string(options.timeout_ms) + " ms");
  if (io::exit_code(status) != 0) throw std::runtime_error(failure());
  if (out.empty()) throw std::runtime_error(name + ": printed nothing");
  return out;
}

}  // namespace grpo::robot
