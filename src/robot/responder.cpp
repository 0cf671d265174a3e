#include "grpo/robot/responder.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <set>
#include <sstream>
#include <stdexcept>

namespace grpo::robot {
namespace {

const std::set<std::string> kStop = {
    "the", "and", "you", "your", "are", "can", "what", "this", "that", "with", "have", "for", "was", "were", "will",
    "our", "its", "it's", "not", "but", "all", "too", "now", "then", "there", "here", "they", "them", "she", "his",
    "her", "him", "who", "why", "how", "did", "does", "let's", "lets", "shall", "should", "would", "could", "we",
    "me", "my", "mine", "yes", "no", "okay", "ok", "look", "see", "like", "want", "some", "just", "very", "really",
    "about", "into", "from", "over", "again", "today", "please", "robot", "cozmo", "hello", "hi", "hey"};
const std::set<std::string> kSad = {"sad", "lost", "hurt", "cry", "crying", "broke", "broken", "sick", "scared", "alone",
                                    "miss", "angry", "mad", "fell", "ouch", "tired", "bored"};
const std::set<std::string> kPlay = {"play", "game", "ball", "draw", "color", "colour", "paint", "build", "blocks",
                                     "dance", "sing", "run", "jump", "together", "fun", "toy", "toys"};

std::string capitalized(std::string w) {
  if (!w.empty()) w[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(w[0])));
  return w;
}

std::string fill(const std::string& pattern, const std::string& noun) {
  std::string out;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    if (pattern.compare(i, 3, "{N}") == 0) {
      out += noun;
      i += 2;
    } else {
      out += pattern[i];
    }
  }
  return out;
}

}  // namespace

std::string first_words(const std::string& text, std::size_t max_words) {
  std::istringstream in(text);
  std::string out, w;
  for (std::size_t n = 0; n < max_words && in >> w; ++n) out += (out.empty() ? "" : " ") + w;
  return out;
}

ToddlerResponder::ToddlerResponder(std::uint64_t seed, std::size_t max_words) : rng_(seed), max_words_(max_words) {
  if (max_words < 2) throw std::invalid_argument("a toddler reply needs at least 2 words");
}

std::string ToddlerResponder::reply(const std::string& human) {
  std::vector<std::string> words;
  std::string w;
  for (char c : human) {
    const auto u = static_cast<unsigned char>(c);
    if (std::isalpha(u) || c == '\'') {
      w += static_cast<char>(std::tolower(u));
    } else if (!w.empty()) {
      words.push_back(w);
      w.clear();
    }
  }
  if (!w.empty()) words.push_back(w);
  bool sad = false, play = false;
  std::string noun;
  for (const auto& x : words) {
    sad = sad || kSad.count(x) > 0;
    play = play || kPlay.count(x) > 0;
    if (x.size() >= 3 && !kStop.count(x) && !kSad.count(x)) noun = x;  // the last content word
  }
  const bool question = human.find('?') != std::string::npos;
  std::vector<std::string> choices;
  if (sad) choices = {"Oh no... Hug?", "Sad? Me help!", "Oh no. Poor you.", "Aww. Me sad too."};
  else if (noun.empty()) choices = {"Yes!", "Ooh!", "Okay! Okay!", "Hi! Me here!"};
  else if (play) choices = {"{N}! Yes! Let's play!", "Together? Yes! {N}!", "Me too! {N}!", "{N}! Me first!"};
  else if (question) choices = {"{N}? Yes! Yes!", "{N}? Me want!", "Hmm... {N}? Okay!", "{N}? Me think yes!"};
  else choices = {"{N}! Wow!", "Ooh, {N}!", "{N}? Me like!", "Yay! {N}!"};
  const auto& pick = choices[std::uniform_int_distribution<std::size_t>(0, choices.size() - 1)(rng_)];
  return first_words(fill(pick, capitalized(noun)), max_words_);
}

CommandResponder::CommandResponder(std::vector<std::string> argv, int timeout_ms, std::size_t max_words)
    : argv_(std::move(argv)), timeout_ms_(timeout_ms), max_words_(max_words) {
  if (argv_.empty()) throw std::invalid_argument("a command responder needs a command");
}

std::string CommandResponder::reply(const std::string& human) {
  const std::string name = "reply command '" + argv_.front() + "'";
  int in_pipe[2], out_pipe[2];
  // Close-on-exec: a command started at the same time by another thread must not inherit these.
  if (::pipe2(in_pipe, O_CLOEXEC) != 0) throw std::runtime_error(name + ": cannot make a pipe: " + std::strerror(errno));
  if (::pipe2(out_pipe, O_CLOEXEC) != 0) {
    const int e = errno;
    ::close(in_pipe[0]);
    ::close(in_pipe[1]);
    throw std::runtime_error(name + ": cannot make a pipe: " + std::strerror(e));
  }
  std::vector<char*> args;
  for (auto& a : argv_) args.push_back(a.data());
  args.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int e = errno;
    for (int fd : {in_pipe[0], in_pipe[1], out_pipe[0], out_pipe[1]}) ::close(fd);
    throw std::runtime_error(name + ": cannot start: " + std::strerror(e));
  }
  if (pid == 0) {
    ::setpgid(0, 0);  // its own process group: a timeout kills what it started too
    ::dup2(in_pipe[0], 0);
    ::dup2(out_pipe[1], 1);
    ::execvp(args[0], args.data());
    ::_exit(127);
  }
  ::close(in_pipe[0]);
  ::close(out_pipe[1]);

  // The utterance, one line of at most 4 KB (what fits a pipe at once: the write never blocks). A
  // command that exits without reading must not kill us with SIGPIPE: it is blocked on this thread
  // for the write and a pending one consumed, so other threads and the process's setting are untouched.
  std::string line = human.substr(0, 4095);
  for (auto& c : line)
    if (c == '\n' || c == '\r') c = ' ';
  line += '\n';
  sigset_t pipe_set, old_set;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  ::pthread_sigmask(SIG_BLOCK, &pipe_set, &old_set);
  ::fcntl(in_pipe[1], F_SETFL, O_NONBLOCK);
  (void)!::write(in_pipe[1], line.data(), line.size());
  ::close(in_pipe[1]);
  const timespec zero{0, 0};
  while (::sigtimedwait(&pipe_set, nullptr, &zero) == SIGPIPE) {
  }
  ::pthread_sigmask(SIG_SETMASK, &old_set, nullptr);

  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms_);
  const auto ms_left = [&] {
    return std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
  };
  std::string out;
  bool timed_out = false;
  for (;;) {
    const auto left = ms_left();
    if (left <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{out_pipe[0], POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(left));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      timed_out = r == 0;
      break;
    }
    char buf[4096];
    const auto n = ::read(out_pipe[0], buf, sizeof buf);
    if (n <= 0) break;
    out.append(buf, static_cast<std::size_t>(n));
    if (out.find('\n') != std::string::npos || out.size() > 65536) break;
  }
  ::close(out_pipe[0]);
  // Reaped within the deadline too: a command that printed its line and hangs is killed.
  int status = 0;
  bool exited = false;
  while (!timed_out) {
    const pid_t w = ::waitpid(pid, &status, WNOHANG);
    if (w == pid || (w < 0 && errno != EINTR)) {
      exited = w == pid;
      break;
    }
    if (ms_left() <= 0) break;
    ::usleep(2000);
  }
  if (!exited) {
    ::kill(-pid, SIGKILL);
    ::kill(pid, SIGKILL);
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
  }
  const bool newline = out.find('\n') != std::string::npos;
  if (timed_out || (!exited && !newline))
    throw std::runtime_error(name + ": no reply within " + std::to_string(timeout_ms_) + " ms");
  if (!newline && (!WIFEXITED(status) || WEXITSTATUS(status) != 0))
    throw std::runtime_error(name + ": " +
                             (WIFEXITED(status) ? "exited with status " + std::to_string(WEXITSTATUS(status))
                                                : "killed by signal " + std::to_string(WTERMSIG(status))));
  const auto reply = first_words(out.substr(0, out.find('\n')), max_words_);
  if (reply.empty()) throw std::runtime_error(name + ": printed no reply");
  return reply;
}

}  // namespace grpo::robot
