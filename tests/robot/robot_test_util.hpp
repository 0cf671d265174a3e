#pragma once
// Helpers of the robot and server tests: a child process with its stdout on a pipe, free loopback
// ports, files that grow.

#include "online/online_test_util.hpp"

#include <zmq.hpp>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

namespace grpo::test {

inline std::string robot_app() {
  const char* path = std::getenv("GRPO_ROBOT");
  if (path == nullptr) throw std::runtime_error("GRPO_ROBOT is not set (run the robot tests through ctest)");
  return path;
}

/// A child process: stdin from `stdin_path` (default /dev/null), stdout on a pipe, stderr to a file.
class Process {
 public:
  Process(const std::vector<std::string>& argv, const std::filesystem::path& stderr_path, const std::string& stdin_path = "/dev/null") {
    int out[2];
    if (::pipe2(out, O_CLOEXEC) != 0) throw std::runtime_error("pipe");
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("fork");
    if (pid_ == 0) {
      const int in = ::open(stdin_path.c_str(), O_RDONLY);
      const int err = ::open(stderr_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      ::dup2(in, 0);
      ::dup2(out[1], 1);
      ::dup2(err, 2);
      std::vector<char*> args;
      std::vector<std::string> copy = argv;
      for (auto& a : copy) args.push_back(a.data());
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    ::close(out[1]);
    out_ = out[0];
  }
  ~Process() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    if (out_ >= 0) ::close(out_);
  }
  /// The next line of its stdout; "" on end of output or after `timeout_ms`.
  std::string read_line(int timeout_ms = 60000) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      const auto nl = buffer_.find('\n');
      if (nl != std::string::npos) {
        auto line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
      if (left <= 0) return "";
      pollfd p{out_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left)) <= 0) continue;
      char buf[4096];
      const auto n = ::read(out_, buf, sizeof buf);
      if (n <= 0) return "";
      buffer_.append(buf, static_cast<std::size_t>(n));
    }
  }
  /// Everything it still prints until it closes its stdout.
  std::string read_rest() {
    std::string all = buffer_;
    buffer_.clear();
    char buf[4096];
    for (;;) {
      const auto n = ::read(out_, buf, sizeof buf);
      if (n <= 0) break;
      all.append(buf, static_cast<std::size_t>(n));
    }
    return all;
  }
  void signal(int sig) { ::kill(pid_, sig); }
  /// Waits for it to exit (killing it after `timeout_ms`); its exit code, or 128 + signal.
  int wait(int timeout_ms = 120000) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    int status = 0;
    for (;;) {
      const pid_t w = ::waitpid(pid_, &status, WNOHANG);
      if (w == pid_) break;
      if (std::chrono::steady_clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, &status, 0);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  std::string buffer_;
};

/// A loopback TCP port that was free a moment ago.
inline std::string free_endpoint(zmq::context_t& ctx) {
  zmq::socket_t s(ctx, zmq::socket_type::pub);
  s.bind("tcp://127.0.0.1:*");
  const auto ep = s.get(zmq::sockopt::last_endpoint);
  s.close();
  return ep;
}

/// Waits until `p` holds at least `n` JSONL records of `type` (or `timeout_ms` passed); returns them.
inline std::vector<nlohmann::json> wait_for_records(const std::filesystem::path& p, const std::string& type, std::size_t n,
                                                    int timeout_ms = 60000) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    std::vector<nlohmann::json> found;
    if (std::filesystem::exists(p)) {
      std::istringstream in(read_file(p));
      for (std::string line; std::getline(in, line);) {
        const auto j = nlohmann::json::parse(line, nullptr, false);
        if (j.is_object() && j.value("type", "") == type) found.push_back(j);
      }
    }
    if (found.size() >= n || std::chrono::steady_clock::now() > deadline) return found;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
}

}  // namespace grpo::test
