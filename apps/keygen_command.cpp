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

// Writes `text` to a new file `path` with `mode` (O_EXCL: the mode holds from the first byte).
void write_new_file(const std::string& path, const std::string& text, mode_t mode) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, mode);
  if (fd < 0) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  const ssize_t n = ::write(fd, text.data(), text.size());
  const int saved = n < 0 ? errno : 0;
  const bool ok = n == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error("cannot write " + path + ": " + (saved != 0 ? std::strerror(saved) : "short write"));
}

void run_keygen(const KeygenArgs& a) {
  const std::string secret = a.out + ".key_secret", pub = a.out + ".key";
  // Both or neither: never a secret beside a public key of another pair.
  for (const auto* path : {&secret, &pub}) {
    std::error_code ec;
    if (std::filesystem::exists(*path, ec) && !a.force)
      throw std::runtime_error("cannot write " + *path + ": it exists (--force replaces the pair)");
  }
  const auto cert = new_curve_key_pair();
  const auto dir = std::filesystem::path(a.out).parent_path();
  if (!dir.empty()) std::filesystem::create_directories(dir);
  ::unlink(secret.c_str());
  ::unlink(pub.c_str());
  write_new_file(secret, io::curve_certificate_text(cert, true), 0600);
  try {
    write_new_file(pub, io::curve_certificate_text(cert, false), 0644);
  } catch (...) {
    ::unlink(secret.c_str());
    throw;
  }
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
