#pragma once
// Shared helpers of the online tests: the shared trained model, the CLI, JSONL files, the synthetic
// records used as dialogue, and a scripted tutor.

#include "test_util.hpp"

#include <grpo/online/emotion_manager.hpp>

#include <nlohmann/json.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace grpo::test {

/// The shared trained model built by the default_model_build CTest fixture.
inline std::filesystem::path test_model_dir() {
  const char* dir = std::getenv("GRPO_TEST_MODEL_DIR");
  if (dir == nullptr) throw std::runtime_error("GRPO_TEST_MODEL_DIR is not set (run the online tests through ctest)");
  if (!std::filesystem::is_directory(std::filesystem::path(dir) / "policy"))
    throw std::runtime_error(std::string("no trained model at ") + dir + " (ctest builds it: default_model_build)");
  return dir;
}

inline std::string cli() {
  const char* path = std::getenv("GRPO_CLI");
  if (path == nullptr) throw std::runtime_error("GRPO_CLI is not set (run the online tests through ctest)");
  return path;
}

inline std::vector<nlohmann::json> read_jsonl(const std::filesystem::path& p) {
  std::vector<nlohmann::json> out;
  std::istringstream in(read_file(p));
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) out.push_back(nlohmann::json::parse(line));
  return out;
}

inline void write_jsonl(const std::filesystem::path& p, const std::vector<nlohmann::json>& lines) {
  std::string s;
  for (const auto& j : lines) s += j.dump() + "\n";
  write_file(p, s);
}

inline std::vector<nlohmann::json> of_type(const std::vector<nlohmann::json>& lines, const std::string& type) {
  std::vector<nlohmann::json> out;
  for (const auto& j : lines)
    if (j.value("type", "") == type) out.push_back(j);
  return out;
}

/// Result of a shell command: exit code, or the signal that killed it.
struct RunResult {
  int exit_code = -1;
  int signal = 0;
};

inline RunResult run_shell(const std::string& command) {
  const int status = std::system(command.c_str());
  RunResult r;
  if (status == -1) throw std::runtime_error("cannot run: " + command);
  // sh reports a child killed by signal N as exit code 128 + N.
  if (WIFEXITED(status)) {
    r.exit_code = WEXITSTATUS(status);
    if (r.exit_code > 128) r.signal = r.exit_code - 128;
  } else if (WIFSIGNALED(status)) {
    r.signal = WTERMSIG(status);
  }
  return r;
}

inline std::string quote(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

/// Records (human, robot, emotion) of a data split of the shared model.
inline std::vector<nlohmann::json> split_records(const std::string& split) {
  return read_jsonl(test_model_dir() / "data" / (split + ".jsonl"));
}

/// Options for the shared model with a fresh state under `dir`.
inline online::OnlineOptions model_options(const std::filesystem::path& state_dir) {
  online::OnlineOptions o;
  o.policy_dir = (test_model_dir() / "policy").string();
  o.init_adapters = (test_model_dir() / "grpo").string();
  o.state_dir = state_dir.string();
  o.num_threads = 1;
  return o;
}

}  // namespace grpo::test

namespace grpo::test {

/// Every regular file under `dir` with its bytes (to check that a directory did not change).
inline std::map<std::string, std::string> snapshot_dir(const std::filesystem::path& dir) {
  std::map<std::string, std::string> out;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir))
    if (e.is_regular_file()) out[std::filesystem::relative(e.path(), dir).string()] = read_file(e.path());
  return out;
}

/// A turn request line and its feedback line for record `r`, with id `id`.
inline nlohmann::json turn_line(const nlohmann::json& r, const std::string& id) {
  return {{"type", "turn"}, {"id", id}, {"human", r.at("human")}, {"robot", r.at("robot")}};
}
inline nlohmann::json feedback_line(const std::string& id, bool approved) {
  return {{"type", "feedback"}, {"id", id}, {"approved", approved}};
}

/// Scoped environment variable.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) { ::setenv(name, value, 1); }
  ~ScopedEnv() { ::unsetenv(name_); }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
};

}  // namespace grpo::test
