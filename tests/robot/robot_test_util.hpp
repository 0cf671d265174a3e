#pragma once
// Helpers of the robot and server tests: free loopback ports, files that grow (and, from
// online_test_util.hpp, a child process with its stdout on a pipe).

#include "online/online_test_util.hpp"

#include <zmq.hpp>

#include <chrono>
#include <thread>

namespace grpo::test {

inline std::string robot_app() {
  const char* path = std::getenv("GRPO_ROBOT");
  if (path == nullptr) throw std::runtime_error("GRPO_ROBOT is not set (run the robot tests through ctest)");
  return path;
}

/// A loopback TCP port that was free a moment ago. Found with a socket of its own context, which is
/// terminated before this returns: a socket's close is asynchronous, and a CURVE client connecting
/// to the port while a plain listener still answered there would fail its handshake with a
/// mechanism mismatch, after which libzmq never reconnects it.
inline std::string free_endpoint() {
  zmq::context_t own;
  zmq::socket_t s(own, zmq::socket_type::pub);
  s.set(zmq::sockopt::linger, 0);
  s.bind("tcp://127.0.0.1:*");
  const auto ep = s.get(zmq::sockopt::last_endpoint);
  s.close();
  own.close();  // waits until the listener is gone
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
