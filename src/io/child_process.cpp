#include "grpo/io/child_process.hpp"

#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <system_error>

extern char** environ;

namespace grpo::io {
namespace {

// The pipes of one start: each end close-on-exec; -1 where none was made.
struct Pipe {
  int read = -1, write = -1;
  void open() {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0) throw std::system_error(errno, std::generic_category());
    read = fds[0];
    write = fds[1];
  }
  static void close(int& fd) {
    if (fd >= 0) ::close(fd);
    fd = -1;
  }
  void close_both() {
    close(read);
    close(write);
  }
};

// The child's environment: the caller's with `set` over it, made before fork (after fork only
// async-signal-safe calls may run, in a program with threads).
std::vector<std::string> environment_with(const std::vector<std::pair<std::string, std::string>>& set) {
  std::vector<std::string> env;
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    const std::string entry(*e);
    bool replaced = false;
    for (const auto& [name, value] : set) replaced = replaced || entry.compare(0, name.size() + 1, name + "=") == 0;
    if (!replaced) env.push_back(entry);
  }
  for (const auto& [name, value] : set) env.push_back(name + "=" + value);
  return env;
}

std::vector<char*> pointers_to(std::vector<std::string>& strings) {
  std::vector<char*> out;
  for (auto& s : strings) out.push_back(s.data());
  out.push_back(nullptr);
  return out;
}

}  // namespace

ChildStartError::ChildStartError(const std::string& program, int error_number)
    : std::runtime_error("cannot start " + program + ": " + std::strerror(error_number)), error_number_(error_number) {}

std::string ChildStartError::reason() const { return std::strerror(error_number_); }

Child start_child(const std::vector<std::string>& argv, const ChildOptions& options) {
  if (argv.empty() || argv.front().empty()) throw std::invalid_argument("start_child: no program to start");
  const std::string program = options.program.empty() ? argv.front() : options.program;
  Pipe in, out, exec_error;  // its stdin, its stdout, exec's errno back to us
  try {
    if (options.pipe_stdin) in.open();
    if (options.pipe_stdout) out.open();
    exec_error.open();
  } catch (const std::system_error& e) {
    for (Pipe* p : {&in, &out, &exec_error}) p->close_both();
    throw ChildStartError(program, e.code().value());
  }
  std::vector<std::string> args_storage = argv;
  auto args = pointers_to(args_storage);
  const bool own_environment = !options.environment.empty();
  std::vector<std::string> env_storage = own_environment ? environment_with(options.environment) : std::vector<std::string>();
  auto env = pointers_to(env_storage);
  const pid_t parent = ::getpid();

  const pid_t pid = ::fork();
  if (pid == 0) {
    // Async-signal-safe calls only from here on.
    if (options.own_process_group) ::setpgid(0, 0);
    if (options.parent_death_signal > 0) {
      ::prctl(PR_SET_PDEATHSIG, options.parent_death_signal);
      if (::getppid() != parent) ::_exit(128 + options.parent_death_signal);  // it ended already
    }
    if (in.read >= 0) ::dup2(in.read, STDIN_FILENO);  // dup2 clears close-on-exec on the copies
    if (out.write >= 0) ::dup2(out.write, STDOUT_FILENO);
    char** envp = own_environment ? env.data() : environ;
    if (options.search_path)
      ::execvpe(program.c_str(), args.data(), envp);
    else
      ::execve(program.c_str(), args.data(), envp);
    const int e = errno;
    (void)!::write(exec_error.write, &e, sizeof e);
    ::_exit(127);
  }
  const int fork_errno = errno;
  Pipe::close(in.read);
  Pipe::close(out.write);
  Pipe::close(exec_error.write);
  if (pid < 0) {
    for (Pipe* p : {&in, &out, &exec_error}) p->close_both();
    throw ChildStartError(program, fork_errno);
  }
  // exec closes the pipe (close-on-exec): end of file. A failed exec writes its errno first.
  int exec_errno = 0;
  ssize_t n;
  while ((n = ::read(exec_error.read, &exec_errno, sizeof exec_errno)) < 0 && errno == EINTR) {
  }
  Pipe::close(exec_error.read);
  if (n == static_cast<ssize_t>(sizeof exec_errno)) {
    in.close_both();
    out.close_both();
    wait_child(pid);
    throw ChildStartError(program, exec_errno);
  }
  Child child;
  child.pid = pid;
  child.stdin_fd = in.write;
  child.stdout_fd = out.read;
  return child;
}

int wait_child(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) break;
  return status;
}

std::string describe_exit(int status) {
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "was killed by signal " + std::to_string(WTERMSIG(status));
  return "stopped";
}

int exit_code(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 1;
}

bool write_all_without_sigpipe(int fd, std::string_view data) {
  sigset_t pipe_set, old_set, pending;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  sigpending(&pending);
  const bool was_pending = sigismember(&pending, SIGPIPE) == 1;
  ::pthread_sigmask(SIG_BLOCK, &pipe_set, &old_set);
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
  ::pthread_sigmask(SIG_SETMASK, &old_set, nullptr);
  return ok;
}

std::string current_executable_path() {
  std::vector<char> buf(4096);
  const auto n = ::readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  if (n <= 0) throw std::runtime_error(std::string("cannot find the running executable (/proc/self/exe): ") + std::strerror(errno));
  return std::string(buf.data(), static_cast<std::size_t>(n));
}

}  // namespace grpo::io
