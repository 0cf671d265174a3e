#pragma once
/// \file
/// Starting, waiting for and writing to child processes (torch-free, Linux): the one place the
/// project forks. `grpo::robot::run_command` (a reply model, espeak-ng), `grpo::online::ProtocolChild`
/// (a `grpo online` on two pipes) and `grpo launch` (the ranks of a data-parallel run) are built on it.
///
///     grpo::io::ChildOptions o;
///     o.pipe_stdin = o.pipe_stdout = true;
///     grpo::io::Child child = grpo::io::start_child({"sort"}, o);   // throws ChildStartError
///     grpo::io::write_all_without_sigpipe(child.stdin_fd, "b\na\n");
///     ::close(child.stdin_fd);
///     ... read child.stdout_fd, close it ...
///     const int status = grpo::io::wait_child(child.pid);          // waitpid's status
///     if (grpo::io::exit_code(status) != 0) std::cerr << "sort " << grpo::io::describe_exit(status) << "\n";
///
/// Every descriptor it makes is close-on-exec in the caller, so that a child another thread starts
/// at the same time inherits none of them; the child's standard error is the caller's.

#include <sys/types.h>

#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace grpo::io {

struct ChildOptions {
  bool search_path = true;         ///< argv[0] looked up in PATH (execvp); false: argv[0] is a path
  std::string program;             ///< the file to run instead of argv[0] (argv[0] is passed as given)
  bool pipe_stdin = false;         ///< its standard input a pipe from Child::stdin_fd
  bool pipe_stdout = false;        ///< its standard output a pipe to Child::stdout_fd
  bool own_process_group = false;  ///< a process group of its own: kill(-pid, ...) reaches what it starts
  int parent_death_signal = 0;     ///< > 0: sent to it when the caller ends (even by SIGKILL)
  std::vector<std::pair<std::string, std::string>> environment;  ///< set in its environment, over the caller's
};

/// A started child; the caller closes the descriptors and reaps it (wait_child).
struct Child {
  pid_t pid = -1;
  int stdin_fd = -1;   ///< with pipe_stdin: writes go to its standard input
  int stdout_fd = -1;  ///< with pipe_stdout: reads come from its standard output
};

/// A child that could not be started; what() is "cannot start PROGRAM: REASON".
class ChildStartError : public std::runtime_error {
 public:
  ChildStartError(const std::string& program, int error_number);
  int error_number() const { return error_number_; }  ///< errno of fork or exec
  std::string reason() const;                           ///< strerror of it: "No such file or directory"

 private:
  int error_number_;
};

/// Starts argv (non-empty) as options say. Returns once it runs the program: a program that cannot
/// be run (not found, not executable) is a ChildStartError here, with exec's reason.
Child start_child(const std::vector<std::string>& argv, const ChildOptions& options = ChildOptions());

/// Waits for the child to end (EINTR retried): waitpid's status.
int wait_child(pid_t pid);
/// "exited with status N" or "was killed by signal N".
std::string describe_exit(int status);
/// The status as a shell gives it: the exit status, or 128 + the signal that ended it.
int exit_code(int status);

/// Writes all of `data` to `fd` with SIGPIPE blocked on this thread: a reader that has gone is a
/// false here, never a signal that ends the caller (a SIGPIPE this raised is consumed; other
/// threads and the process's signal setting are untouched).
bool write_all_without_sigpipe(int fd, std::string_view data);

/// The path of the running executable (/proc/self/exe): how a command starts another of itself.
std::string current_executable_path();

}  // namespace grpo::io
