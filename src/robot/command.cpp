#include "grpo/robot/command.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <algorithm>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace grpo::robot {
namespace {

// The input, one line of at most 4 KB (what fits a pipe at once: the write never blocks). A command
// that exits without reading must not kill us with SIGPIPE: it is blocked on this thread for the
// write and a pending one consumed, so other threads and the process's setting are untouched.
void write_input(int fd, const std::string& input) {
  std::string line = input.substr(0, 4095);
  for (auto& c : line)
    if (c == '\n' || c == '\r') c = ' ';
  line += '\n';
  sigset_t pipe_set, old_set;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  ::pthread_sigmask(SIG_BLOCK, &pipe_set, &old_set);
  ::fcntl(fd, F_SETFL, O_NONBLOCK);
  (void)!::write(fd, line.data(), line.size());
  ::close(fd);
  const timespec zero{0, 0};
  while (::sigtimedwait(&pipe_set, nullptr, &zero) == SIGPIPE) {
  }
  ::pthread_sigmask(SIG_SETMASK, &old_set, nullptr);
}

}  // namespace

std::string run_command(const std::vector<std::string>& argv, const std::string& input, const CommandOptions& options) {
  if (argv.empty() || argv.front().empty()) throw std::invalid_argument(options.what + ": no command given");
  const std::string name = options.what + " '" + argv.front() + "'";
  int in_pipe[2], out_pipe[2];
  // Close-on-exec: a command started at the same time by another thread must not inherit these.
  if (::pipe2(in_pipe, O_CLOEXEC) != 0) throw std::runtime_error(name + ": cannot make a pipe: " + std::strerror(errno));
  if (::pipe2(out_pipe, O_CLOEXEC) != 0) {
    const int e = errno;
    ::close(in_pipe[0]);
    ::close(in_pipe[1]);
    throw std::runtime_error(name + ": cannot make a pipe: " + std::strerror(e));
  }
  std::vector<std::string> copy = argv;
  std::vector<char*> args;
  for (auto& a : copy) args.push_back(a.data());
  args.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int e = errno;
    for (int fd : {in_pipe[0], in_pipe[1], out_pipe[0], out_pipe[1]}) ::close(fd);
    throw std::runtime_error(name + ": cannot start: " + std::strerror(e));
  }
  if (pid == 0) {
    ::setpgid(0, 0);  // its own process group: a timeout kills what it started too
    ::dup2(in_pipe[0], 0);
    ::dup2(out_pipe[1], 1);
    ::execvp(args[0], args.data());
    ::_exit(127);
  }
  ::close(in_pipe[0]);
  ::close(out_pipe[1]);
  write_input(in_pipe[1], input);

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
    pollfd p{out_pipe[0], POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(left));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      timed_out = r == 0;
      break;
    }
    char buf[65536];
    const auto n = ::read(out_pipe[0], buf, sizeof buf);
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
  ::close(out_pipe[0]);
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
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
  }
  const auto failure = [&] {
    return name + ": " + (WIFEXITED(status) ? "exited with status " + std::to_string(WEXITSTATUS(status))
                                            : "killed by signal " + std::to_string(WTERMSIG(status)));
  };
  if (too_long) throw std::runtime_error(name + ": printed more than " + std::to_string(options.max_output) + " bytes");
  if (first_line) {
    const bool newline = out.find('\n') != std::string::npos;
    if (timed_out || (!exited && !newline))
      throw std::runtime_error(name + ": no reply within " + std::to_string(options.timeout_ms) + " ms");
    if (!newline && (!WIFEXITED(status) || WEXITSTATUS(status) != 0)) throw std::runtime_error(failure());
    return out.substr(0, out.find('\n'));
  }
  if (timed_out || !exited || !closed)
    throw std::runtime_error(name + ": not done within " + std::to_string(options.timeout_ms) + " ms");
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) throw std::runtime_error(failure());
  if (out.empty()) throw std::runtime_error(name + ": printed nothing");
  return out;
}

}  // namespace grpo::robot
