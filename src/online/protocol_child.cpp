#include "grpo/online/protocol_child.hpp"

#include "detail/text_util.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace grpo::online {
namespace {

// Writes all of `data` to a pipe with SIGPIPE blocked on this thread, so that a reader that has
// gone is an EPIPE here, not a signal that ends the caller; a SIGPIPE this raised is consumed.
bool write_all_without_sigpipe(int fd, const std::string& data) {
  sigset_t pipe_set, old_set;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  sigset_t pending;
  sigpending(&pending);
  const bool was_pending = sigismember(&pending, SIGPIPE) == 1;
  pthread_sigmask(SIG_BLOCK, &pipe_set, &old_set);
  bool ok = true;
  for (std::size_t done = 0; done < data.size();) {
    const auto n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      ok = false;
      break;
    }
    done += static_cast<std::size_t>(n);
  }
  if (!ok && !was_pending) {
    const timespec zero{0, 0};
    while (sigtimedwait(&pipe_set, nullptr, &zero) < 0 && errno == EINTR) {
    }
  }
  pthread_sigmask(SIG_SETMASK, &old_set, nullptr);
  return ok;
}

void close_fd(int& fd) {
  if (fd >= 0) ::close(fd);
  fd = -1;
}

}  // namespace

ProtocolChild::ProtocolChild(const std::vector<std::string>& argv) {
  if (argv.empty() || argv[0].empty()) throw std::invalid_argument("protocol child: no program to start");
  program_ = argv[0];
  // Every descriptor close-on-exec: a child started at the same time by another thread inherits
  // none of them. The third pipe carries exec's errno back when the start fails.
  int pipes[3][2];  // the child's stdin, its stdout, exec's errno
  for (int k = 0; k < 3; ++k)
    if (::pipe2(pipes[k], O_CLOEXEC) != 0) {
      const int e = errno;
      for (int done = 0; done < k; ++done) {
        ::close(pipes[done][0]);
        ::close(pipes[done][1]);
      }
      throw std::runtime_error("cannot start " + program_ + ": pipe: " + std::strerror(e));
    }
  int* to_child = pipes[0];
  int* from_child = pipes[1];
  int* exec_error = pipes[2];
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_ = ::fork();
  if (pid_ == 0) {
    ::dup2(to_child[0], STDIN_FILENO);  // dup2 clears close-on-exec on the copies
    ::dup2(from_child[1], STDOUT_FILENO);
    ::execv(args[0], args.data());
    const int e = errno;
    (void)!::write(exec_error[1], &e, sizeof e);
    ::_exit(127);
  }
  const int fork_errno = errno;
  ::close(to_child[0]);
  ::close(from_child[1]);
  ::close(exec_error[1]);
  in_ = to_child[1];
  out_ = from_child[0];
  if (pid_ < 0) {
    ::close(exec_error[0]);
    close_fd(in_);
    close_fd(out_);
    throw std::runtime_error("cannot start " + program_ + ": fork: " + std::strerror(fork_errno));
  }
  int exec_errno = 0;
  ssize_t n;
  while ((n = ::read(exec_error[0], &exec_errno, sizeof exec_errno)) < 0 && errno == EINTR) {
  }
  ::close(exec_error[0]);
  if (n == static_cast<ssize_t>(sizeof exec_errno)) {  // exec failed: reap the child, say why
    close_fd(in_);
    close_fd(out_);
    while (::waitpid(pid_, nullptr, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
    throw std::runtime_error("cannot start " + program_ + ": " + std::strerror(exec_errno));
  }
}

ProtocolChild::~ProtocolChild() {
  close_input();
  close_fd(out_);
  if (pid_ > 0)
    while (::waitpid(pid_, nullptr, 0) < 0 && errno == EINTR) {
    }
}

std::string ProtocolChild::who() const { return program_ + " (pid " + std::to_string(pid_) + ")"; }

void ProtocolChild::send(const nlohmann::json& message) {
  if (in_ < 0) throw std::logic_error("protocol child: send() after close_input() to " + who());
  if (!write_all_without_sigpipe(in_, message.dump() + "\n"))
    throw std::runtime_error(who() + " stopped reading its input (see its error above)");
}

nlohmann::json ProtocolChild::receive(int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    const auto nl = buffer_.find('\n');
    if (nl != std::string::npos) {
      const auto line = buffer_.substr(0, nl);
      buffer_.erase(0, nl + 1);
      auto j = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
      if (j.is_discarded())
        throw std::runtime_error(who() + " wrote a line that is not JSON: \"" + detail::printable(line) + "\"");
      return j;
    }
    int wait_ms = -1;
    if (timeout_ms > 0) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) {
        kill();
        throw std::runtime_error(who() + " sent nothing for " + std::to_string(timeout_ms) + " ms: stopped it");
      }
      wait_ms = static_cast<int>(left.count());
    }
    pollfd p{out_, POLLIN, 0};
    const int ready = ::poll(&p, 1, wait_ms);
    if (ready < 0 && errno == EINTR) continue;
    if (ready == 0) continue;  // the deadline is checked above
    char chunk[4096];
    const auto n = ::read(out_, chunk, sizeof chunk);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error(who() + " ended its output early (see its error above)");
    buffer_.append(chunk, static_cast<std::size_t>(n));
  }
}

void ProtocolChild::close_input() { close_fd(in_); }

int ProtocolChild::wait() {
  if (pid_ <= 0) throw std::logic_error("protocol child: wait() for " + program_ + ", which was already reaped");
  int status = 0;
  while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

void ProtocolChild::kill() {
  if (pid_ > 0) ::kill(pid_, SIGKILL);
}

std::string current_executable_path() {
  std::vector<char> buf(4096);
  const auto n = ::readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  if (n <= 0) throw std::runtime_error(std::string("cannot find the running executable (/proc/self/exe): ") + std::strerror(errno));
  return std::string(buf.data(), static_cast<std::size_t>(n));
}

}  // namespace grpo::online
