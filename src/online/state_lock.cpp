#include "grpo/online/state_lock.hpp"

#include <nlohmann/json.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace grpo::online {
namespace {

// This process's command line, its arguments joined by spaces (from /proc/self/cmdline).
std::string own_command() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  std::string raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  while (!raw.empty() && raw.back() == '\0') raw.pop_back();
  for (auto& c : raw)
    if (c == '\0') c = ' ';
  return raw.size() > 300 ? raw.substr(0, 300) + " ..." : raw;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

// Who holds the lock, from the record it wrote (best effort: it may be writing it right now).
std::string holder_of(int fd) {
  std::string text;
  char buf[1024];
  for (off_t at = 0;;) {
    const auto n = ::pread(fd, buf, sizeof buf, at);
    if (n <= 0) break;
    text.append(buf, static_cast<std::size_t>(n));
    at += n;
    if (text.size() > 8192) break;
  }
  const auto j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object() || !j.contains("pid")) return "another process";
  std::string out = "PID " + j["pid"].dump();
  if (j.contains("command") && j["command"].is_string()) out += " (" + j["command"].get<std::string>() + ")";
  if (j.contains("since") && j["since"].is_string()) out += " since " + j["since"].get<std::string>();
  return out;
}

}  // namespace

StateLock::StateLock(const std::string& dir) : path_(dir + "/LOCK") {
  fd_ = ::open(path_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw std::runtime_error(path_ + ": cannot open the state's lock file: " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    const auto holder = err == EWOULDBLOCK ? holder_of(fd_) : std::string();
    ::close(fd_);
    fd_ = -1;
    if (err == EWOULDBLOCK)
      throw std::runtime_error("state " + dir + " is in use by " + holder +
                               ": one process at a time writes a state (stop it, or use another --state)");
    throw std::runtime_error(path_ + ": cannot lock: " + std::strerror(err));
  }
  const auto record = nlohmann::json{{"pid", static_cast<long long>(::getpid())}, {"command", own_command()},
                                     {"since", utc_now()}}
                          .dump() +
                      "\n";
  // The record is for people reading the error; the lock itself is the flock.
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, record.data(), record.size(), 0) != static_cast<ssize_t>(record.size())) {
    // A state whose disk is full still opens; the next opener just cannot say who holds it.
  }
}

StateLock::~StateLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the descriptor releases the lock
}

}  // namespace grpo::online
