// grpo keygen: a ZeroMQ CURVE key pair for grpo serve and its clients (docs/protocol.md
// "Authenticated serving"): OUT.key, the public certificate to share, and OUT.key_secret, the
// secret one (mode 0600), in the czmq/pyzmq certificate format.

#include "commands.hpp"
#include "curve_keys.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <iostream>

namespace grpo::apps {
namespace {

struct KeygenArgs {
  std::string out;
  bool force = false;
};

// Writes `text` to `path` with `mode`, refusing an existing file unless `force`.
void write_new_file(const std::string& path, const std::string& text, mode_t mode, bool force) {
  if (force) ::unlink(path.c_str());
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
  if (fd < 0)
    throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno) +
                             (errno == EEXIST ? " (--force replaces it)" : ""));
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
  const int saved = errno;
  ::close(fd);
  if (!ok) throw std::runtime_error("cannot write " + path + ": " + std::strerror(saved));
}

void run_keygen(const KeygenArgs& a) {
  const auto cert = new_curve_key_pair();
  const auto dir = std::filesystem::path(a.out).parent_path();
  if (!dir.empty()) std::filesystem::create_directories(dir);
  write_new_file(a.out + ".key_secret", io::curve_certificate_text(cert, true), 0600, a.force);
  write_new_file(a.out + ".key", io::curve_certificate_text(cert, false), 0644, a.force);
  std::cout << a.out << ".key: the public key (" << cert.public_key << "), to share\n"
            << a.out << ".key_secret: the secret key, for this side alone\n";
}

}  // namespace

void add_keygen_command(CLI::App& app) {
  auto a = std::make_shared<KeygenArgs>();
  auto* cmd = app.add_subcommand("keygen", "A ZeroMQ CURVE key pair for grpo serve and its clients (OUT.key, OUT.key_secret)");
  cmd->add_option("--out", a->out, "Where to write: OUT.key (public) and OUT.key_secret (secret, mode 0600)")->required();
  cmd->add_flag("--force", a->force, "Replace existing files");
  cmd->callback([a] { run_keygen(*a); });
}

}  // namespace grpo::apps
