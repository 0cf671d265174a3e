// Child processes (grpo/io/child_process.hpp): pipes both ways, PATH or a path, the environment
// set over the caller's, another file run under argv[0], its own process group, a start that
// fails with exec's reason, exit statuses in words and as a shell gives them, and a write to a
// child that stopped reading (false, no SIGPIPE here).

#include <grpo/io/child_process.hpp>

#include "test_util.hpp"

#include <doctest/doctest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <stdexcept>
#include <string>

namespace {

using grpo::io::Child;
using grpo::io::ChildOptions;
using grpo::io::start_child;

// Everything the child prints until it closes its output, then its status.
std::string read_all(int fd) {
  std::string out;
  char buf[4096];
  for (;;) {
    const auto n = ::read(fd, buf, sizeof buf);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  return out;
}

ChildOptions piped() {
  ChildOptions o;
  o.pipe_stdin = o.pipe_stdout = true;
  return o;
}

}  // namespace

TEST_CASE("child process: pipes both ways, the program found in PATH, its exit status") {
  auto o = piped();
  const Child sort = start_child({"sort"}, o);
  CHECK(grpo::io::write_all_without_sigpipe(sort.stdin_fd, "b\na\n"));
  ::close(sort.stdin_fd);
  CHECK(read_all(sort.stdout_fd) == "a\nb\n");
  CHECK(grpo::io::exit_code(grpo::io::wait_child(sort.pid)) == 0);

  o.pipe_stdin = false;
  const Child three = start_child({"sh", "-c", "exit 3"}, o);
  ::close(three.stdout_fd);
  const int status = grpo::io::wait_child(three.pid);
  CHECK(grpo::io::exit_code(status) == 3);
  CHECK(grpo::io::describe_exit(status) == "exited with status 3");
}

TEST_CASE("child process: the environment over the caller's, another file under argv[0], its own group") {
  ::setenv("GRPO_CHILD_TEST_KEPT", "kept", 1);
  ::setenv("GRPO_CHILD_TEST_SET", "before", 1);
  auto o = piped();
  o.pipe_stdin = false;
  o.environment = {{"GRPO_CHILD_TEST_SET", "after"}, {"GRPO_CHILD_TEST_NEW", "new"}};
  o.program = "/bin/sh";
  o.search_path = false;
  o.own_process_group = true;
  const Child child = start_child({"not-a-program", "-c",
                                   "echo \"$0 $GRPO_CHILD_TEST_KEPT $GRPO_CHILD_TEST_SET $GRPO_CHILD_TEST_NEW\"; "
                                   "cut -d ' ' -f 5 /proc/$$/stat"},
                                  o);
  const auto out = read_all(child.stdout_fd);
  CHECK(grpo::io::wait_child(child.pid) == 0);
  CHECK(out == "not-a-program kept after new\n" + std::to_string(child.pid) + "\n");
  ::unsetenv("GRPO_CHILD_TEST_KEPT");
  ::unsetenv("GRPO_CHILD_TEST_SET");
}

TEST_CASE("child process: a program that cannot start is an error with exec's reason") {
  CHECK_THROWS_WITH_AS(start_child({"/nonexistent/tool"}), "cannot start /nonexistent/tool: No such file or directory",
                       grpo::io::ChildStartError);
  CHECK_THROWS_WITH_AS(start_child({"no-such-command-anywhere-grpo"}),
                       "cannot start no-such-command-anywhere-grpo: No such file or directory", grpo::io::ChildStartError);
  const grpo::test::TempDir tmp;
  try {
    start_child({tmp.path().string()});  // a directory: never executable
    FAIL("started");
  } catch (const grpo::io::ChildStartError& e) {
    CHECK(e.reason() == "Permission denied");
  }
  CHECK_THROWS_AS(start_child({}), std::invalid_argument);
}

TEST_CASE("child process: a child killed is 128 + the signal; a write to one that stopped reading is false") {
  auto o = piped();
  const Child gone = start_child({"true"}, o);
  ::close(gone.stdout_fd);
  CHECK(grpo::io::wait_child(gone.pid) == 0);
  const std::string big(1 << 20, 'x');  // more than a pipe holds: the write meets the closed end
  CHECK_FALSE(grpo::io::write_all_without_sigpipe(gone.stdin_fd, big));
  ::close(gone.stdin_fd);
  sigset_t pending;
  sigpending(&pending);
  CHECK(sigismember(&pending, SIGPIPE) == 0);  // consumed, never delivered

  const Child sleeper = start_child({"sleep", "30"});
  ::kill(sleeper.pid, SIGKILL);
  const int status = grpo::io::wait_child(sleeper.pid);
  CHECK(grpo::io::exit_code(status) == 128 + SIGKILL);
  CHECK(grpo::io::describe_exit(status) == "was killed by signal 9");
}

TEST_CASE("child process: current_executable_path names this test binary") {
  CHECK(grpo::io::current_executable_path().find("grpo_core_tests") != std::string::npos);
}
