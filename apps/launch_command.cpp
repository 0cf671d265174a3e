// grpo launch: N local ranks of a data-parallel command for a quick try (torchrun's
// --standalone, without Python): each child gets WORLD_SIZE, RANK, LOCAL_RANK, MASTER_ADDR and
// MASTER_PORT; when one fails the others are stopped and its status is the launcher's.

#include "commands.hpp"
#include "stop_signals.hpp"

#include <grpo/io/child_process.hpp>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace grpo::apps {
namespace {

struct LaunchArgs {
  int ranks = 2;
  int master_port = 0;
  std::vector<std::string> command;
};

volatile std::sig_atomic_t g_signal = 0;
void remember_signal(int sig) { g_signal = sig; }

// A port nobody listens on now (the kernel's pick); rank 0 binds it a moment later.
int free_loopback_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw std::runtime_error("cannot open a socket to find a free port");
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof(a);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error("cannot find a free port on 127.0.0.1 (give one with --master-port)");
  return ntohs(a.sin_port);
}

pid_t start_rank(const std::vector<std::string>& command, int rank, int ranks, int port) {
  const auto world = std::to_string(ranks), r = std::to_string(rank);
  io::ChildOptions o;
  o.environment = {{"WORLD_SIZE", world}, {"LOCAL_WORLD_SIZE", world}, {"RANK", r}, {"LOCAL_RANK", r},
                   {"MASTER_ADDR", "127.0.0.1"}, {"MASTER_PORT", std::to_string(port)}};
  o.parent_death_signal = SIGTERM;  // a launcher killed outright (SIGKILL) takes its ranks with it
  if (command.front() == "grpo") o.program = io::current_executable_path();  // this very binary
  return io::start_child(command, o).pid;
}

int run_launch(const LaunchArgs& a) {
  const int port = a.master_port != 0 ? a.master_port : free_loopback_port();
  if (std::getenv("OMP_NUM_THREADS") == nullptr) {
    // The ranks share this host's cores (as torchrun does, say it rather than oversubscribe).
    const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
    const auto threads = std::to_string(std::max(1u, cores / static_cast<unsigned>(a.ranks)));
    ::setenv("OMP_NUM_THREADS", threads.c_str(), 1);
    std::cerr << "grpo launch: " << a.ranks << " ranks on " << cores << " cores, OMP_NUM_THREADS=" << threads
              << " each (set it to choose)\n";
  }
  on_stop_signals(remember_signal);
  std::vector<pid_t> pids;
  try {
    for (int r = 0; r < a.ranks; ++r) pids.push_back(start_rank(a.command, r, a.ranks, port));
  } catch (...) {
    for (const pid_t pid : pids) ::kill(pid, SIGTERM);  // those started would wait for the rest
    for (const pid_t pid : pids) io::wait_child(pid);
    throw;
  }

  const auto rank_of = [&pids](pid_t pid) {
    for (std::size_t r = 0; r < pids.size(); ++r)
      if (pids[r] == pid) return static_cast<int>(r);
    return -1;
  };
  int running = a.ranks, result = 0;
  bool stopping = false;
  auto stop_deadline = std::chrono::steady_clock::time_point::max();
  const auto stop_all = [&](int sig) {
    for (std::size_t r = 0; r < pids.size(); ++r)
      if (pids[r] > 0) ::kill(pids[r], sig);
  };
  while (running > 0) {
    if (g_signal != 0 && !stopping) {
      std::cerr << "grpo launch: signal " << g_signal << ", passing it to every rank\n";
      stop_all(g_signal);
      stopping = true;
      result = 128 + g_signal;
      stop_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    }
    if (stopping && std::chrono::steady_clock::now() > stop_deadline) {
      std::cerr << "grpo launch: the remaining ranks did not stop within 10 s; killing them\n";
      stop_all(SIGKILL);
      stop_deadline = std::chrono::steady_clock::time_point::max();
    }
    // Polled, never blocking: a signal that arrives between the check above and a blocking wait
    // would otherwise wait for a rank to end.
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      continue;
    }
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    const int rank = rank_of(pid);
    if (rank < 0) continue;
    pids[static_cast<std::size_t>(rank)] = -1;
    --running;
    const bool failed = io::exit_code(status) != 0;
    if (failed && !stopping) {
      std::cerr << "grpo launch: rank " << rank << " " << io::describe_exit(status) << "; stopping the other "
                << running << " rank" << (running == 1 ? "" : "s") << "\n";
      result = io::exit_code(status);
      stop_all(SIGTERM);
      stopping = true;
      stop_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    }
  }
  return result;
}

}  // namespace

void add_launch_command(CLI::App& app) {
  auto a = std::make_shared<LaunchArgs>();
  auto* cmd = app.add_subcommand("launch", "Run N local ranks of a data-parallel grpo sft or grpo train (grpo launch -n 2 -- grpo sft ...)");
  cmd->add_option("-n,--ranks", a->ranks, "Number of ranks")->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--master-port", a->master_port, "Rendezvous port on 127.0.0.1 (default: a free one)")
      ->check(CLI::Range(0, 65535));
  cmd->add_option("command", a->command, "The command every rank runs, after --; 'grpo' is this binary")
      ->required()
      ->expected(-1);
  cmd->callback([a] {
    const int rc = run_launch(*a);
    if (rc != 0) std::exit(rc);
  });
}

}  // namespace grpo::apps
