#pragma once
// A child process driven over pipes (stdin/stdout), one JSON object per line: how grpo tutor and
// grpo bench talk to `grpo online` exactly as a robot stack would (docs/protocol.md).

#include <nlohmann/json.hpp>

#include <poll.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

namespace grpo::apps {

// A child process with its stdin and stdout on pipes.
class Child {
 public:
  explicit Child(const std::vector<std::string>& argv) {
    int to_child[2], from_child[2];
    if (::pipe(to_child) != 0 || ::pipe(from_child) != 0) throw std::runtime_error("cannot create pipes");
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("cannot fork");
    if (pid_ == 0) {
      ::dup2(to_child[0], STDIN_FILENO);
      ::dup2(from_child[1], STDOUT_FILENO);
      ::close(to_child[0]);
      ::close(to_child[1]);
      ::close(from_child[0]);
      ::close(from_child[1]);
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      std::perror(("grpo: cannot start " + argv[0]).c_str());
      ::_exit(127);
    }
    ::close(to_child[0]);
    ::close(from_child[1]);
    in_ = ::fdopen(to_child[1], "w");
    out_ = from_child[0];
  }
  ~Child() {
    close_input();
    if (out_ >= 0) ::close(out_);
    if (pid_ > 0) ::waitpid(pid_, nullptr, 0);
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  void send(const nlohmann::json& j) {
    const auto line = j.dump() + "\n";
    if (std::fwrite(line.data(), 1, line.size(), in_) != line.size() || std::fflush(in_) != 0)
      throw std::runtime_error("grpo online stopped reading (see its error above)");
  }
  /// The next line as JSON; throws when the child closed its output, or (timeout_ms > 0) sent no
  /// whole line for that long: then the child is killed, so that nothing waits for it.
  nlohmann::json receive(int timeout_ms = 0) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      const auto nl = buffer_.find('\n');
      if (nl != std::string::npos) {
        const auto line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return nlohmann::json::parse(line);
      }
      int wait = -1;
      if (timeout_ms > 0) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
        if (left.count() <= 0) {
          kill();
          throw std::runtime_error("grpo online sent nothing for " + std::to_string(timeout_ms) + " ms: stopped it");
        }
        wait = static_cast<int>(left.count());
      }
      pollfd p{out_, POLLIN, 0};
      const int ready = ::poll(&p, 1, wait);
      if (ready < 0 && errno == EINTR) continue;
      if (ready == 0) continue;  // the deadline is checked above
      char chunk[4096];
      const auto n = ::read(out_, chunk, sizeof chunk);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) throw std::runtime_error("grpo online ended early (see its error above)");
      buffer_.append(chunk, static_cast<std::size_t>(n));
    }
  }
  /// SIGKILL (the destructor then only reaps it).
  void kill() {
    if (pid_ > 0) ::kill(pid_, SIGKILL);
  }
  pid_t pid() const { return pid_; }
  void close_input() {
    if (in_ != nullptr) std::fclose(in_);
    in_ = nullptr;
  }
  int wait() {
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

 private:
  pid_t pid_ = -1;
  std::FILE* in_ = nullptr;
  int out_ = -1;
  std::string buffer_;  // read from out_, not yet returned
};

inline std::string self_path() {
  std::vector<char> buf(4096);
  const auto n = ::readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  if (n <= 0) throw std::runtime_error("cannot find the grpo binary (/proc/self/exe)");
  return std::string(buf.data(), static_cast<std::size_t>(n));
}

}  // namespace grpo::apps
