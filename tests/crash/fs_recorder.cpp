// An LD_PRELOAD library that records the file-system operations a process makes under one
// directory, for the crash-state exploration of tests/crash (docs/reliability.md "Crash states").
//
//     GRPO_FSREC_ROOT=/tmp/x GRPO_FSREC_TRACE=/tmp/trace.txt LD_PRELOAD=libgrpo_fs_recorder.so grpo online ...
//
// It wraps the libc calls that create, write, sync, rename and remove files (those the project's
// own code and libstdc++'s <filesystem> and <fstream> make) and appends one line per operation on
// a path under GRPO_FSREC_ROOT to GRPO_FSREC_TRACE, in the order the process made them, with the
// bytes written; what the process writes to stdout through fwrite(3) (its protocol replies) is
// recorded too, so that an explorer knows what was acknowledged at each point. Several processes
// may append to one trace one after another. Every call is passed on unchanged. A call this file
// does not model on a path under the root (link, symlink, truncate by name) is recorded as
// `unsupported`, so that the explorer refuses the trace rather than build wrong states; the
// explorer also checks that replaying the whole trace gives the directory the process left.
//
// Lines (tab-separated, paths relative to the root, bytes in hex):
//     root INO                          the root directory's inode, once per process
//     open PATH INO CREATED TRUNCATED   a file opened (created now: 1; emptied by O_TRUNC: 1)
//     mkdir PATH INO
//     write INO OFFSET HEX
//     truncate INO SIZE
//     sync INO                          fsync or fdatasync of a file or a directory (before the call)
//     rename FROM TO
//     unlink PATH | rmdir PATH
//     out HEX                           bytes written to stdout
//     unsupported CALL PATH

#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif

#include <dlfcn.h>
#include <fcntl.h>
#include <stdarg.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <string>
#include <unordered_map>

namespace {

namespace fs = std::filesystem;

template <class F>
F real(const char* name) {
  return reinterpret_cast<F>(dlsym(RTLD_NEXT, name));
}

using open_t = int (*)(const char*, int, ...);
using openat_t = int (*)(int, const char*, int, ...);
using write_t = ssize_t (*)(int, const void*, size_t);
using pwrite_t = ssize_t (*)(int, const void*, size_t, off_t);
using writev_t = ssize_t (*)(int, const struct iovec*, int);
using ftruncate_t = int (*)(int, off_t);
using fsync_t = int (*)(int);
using rename_t = int (*)(const char*, const char*);
using renameat_t = int (*)(int, const char*, int, const char*);
using unlink_t = int (*)(const char*);
using unlinkat_t = int (*)(int, const char*, int);
using mkdir_t = int (*)(const char*, mode_t);
using mkdirat_t = int (*)(int, const char*, mode_t);
using close_t = int (*)(int);
using fwrite_t = size_t (*)(const void*, size_t, size_t, FILE*);
using path2_t = int (*)(const char*, const char*);
using truncate_t = int (*)(const char*, off_t);

struct Recorder {
  std::mutex mutex;
  int trace = -1;
  std::string root;  // absolute, normalised, no trailing '/'
  std::unordered_map<int, std::string> fd_path;  // every open descriptor's absolute path
  std::unordered_map<int, bool> fd_append;
};

Recorder& recorder() {
  static Recorder* r = new Recorder;  // never destroyed: calls may come during exit
  return *r;
}

thread_local int t_depth = 0;  // > 0 inside the recorder: its own calls are not recorded
struct Inside {
  Inside() { ++t_depth; }
  ~Inside() { --t_depth; }
};

bool active() { return recorder().trace >= 0 && t_depth == 0; }

void emit(const std::string& line) {
  static const auto raw_write = real<write_t>("write");
  auto& r = recorder();
  std::string l = line + "\n";
  std::size_t done = 0;
  while (done < l.size()) {
    const ssize_t n = raw_write(r.trace, l.data() + done, l.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) std::abort();  // a trace with a hole would build wrong states
    done += static_cast<std::size_t>(n);
  }
}

std::string hex(const void* data, std::size_t n) {
  static const char* digits = "0123456789abcdef";
  std::string s;
  s.reserve(2 * n);
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < n; ++i) {
    s.push_back(digits[p[i] >> 4]);
    s.push_back(digits[p[i] & 15]);
  }
  return s;
}

std::string absolute(int dirfd, const char* path) {
  if (path == nullptr) return {};
  fs::path p(path);
  if (p.is_relative()) {
    if (dirfd == AT_FDCWD) {
      char cwd[4096];
      if (getcwd(cwd, sizeof cwd) == nullptr) return {};
      p = fs::path(cwd) / p;
    } else {
      auto it = recorder().fd_path.find(dirfd);
      if (it == recorder().fd_path.end()) return {};
      p = fs::path(it->second) / p;
    }
  }
  std::string s = p.lexically_normal().string();
  while (s.size() > 1 && s.back() == '/') s.pop_back();
  return s;
}

// The path relative to the root ("." for the root itself), or "" when it is not under the root.
std::string relative(const std::string& abs) {
  const auto& root = recorder().root;
  if (abs == root) return ".";
  if (abs.size() > root.size() && abs.compare(0, root.size(), root) == 0 && abs[root.size()] == '/')
    return abs.substr(root.size() + 1);
  return {};
}

long long inode_of_fd(int fd) {
  struct stat st {};
  return fstat(fd, &st) == 0 ? static_cast<long long>(st.st_ino) : -1;
}

long long inode_of_path(const std::string& abs) {
  struct stat st {};
  return lstat(abs.c_str(), &st) == 0 ? static_cast<long long>(st.st_ino) : -1;
}

__attribute__((constructor)) void start() {
  const char* root = std::getenv("GRPO_FSREC_ROOT");
  const char* trace = std::getenv("GRPO_FSREC_TRACE");
  if (root == nullptr || trace == nullptr) return;
  Inside inside;
  auto& r = recorder();
  std::error_code ec;
  r.root = fs::weakly_canonical(root, ec).string();
  if (ec) std::abort();
  static const auto raw_open = real<open_t>("open");
  r.trace = raw_open(trace, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (r.trace < 0) std::abort();
  std::lock_guard<std::mutex> lock(r.mutex);
  emit("root\t" + std::to_string(inode_of_path(r.root)));
}

// After an open that returned `fd`: remember the descriptor; record it when it is under the root.
void opened(int fd, const std::string& abs, int flags, bool existed) {
  if (fd < 0) return;
  auto& r = recorder();
  std::lock_guard<std::mutex> lock(r.mutex);
  r.fd_path[fd] = abs;
  r.fd_append[fd] = (flags & O_APPEND) != 0;
  const auto rel = relative(abs);
  if (rel.empty() || rel == ".") return;
  const bool created = !existed;
  const bool truncated = existed && (flags & O_TRUNC) != 0 && (flags & O_ACCMODE) != O_RDONLY;
  emit("open\t" + rel + "\t" + std::to_string(inode_of_fd(fd)) + "\t" + (created ? "1" : "0") + "\t" + (truncated ? "1" : "0"));
}

bool exists(const std::string& abs) {
  struct stat st {};
  return lstat(abs.c_str(), &st) == 0;
}

int do_openat(int dirfd, const char* path, int flags, mode_t mode, const char* which) {
  static const auto raw_openat = real<openat_t>("openat");
  static const auto raw_open = real<open_t>("open");
  if (!active()) return std::strcmp(which, "open") == 0 ? raw_open(path, flags, mode) : raw_openat(dirfd, path, flags, mode);
  Inside inside;
  std::string abs;
  {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    abs = absolute(dirfd, path);
  }
  const bool existed = abs.empty() ? true : exists(abs);
  const int fd = std::strcmp(which, "open") == 0 ? raw_open(path, flags, mode) : raw_openat(dirfd, path, flags, mode);
  if (!abs.empty()) opened(fd, abs, flags, existed);
  return fd;
}

void record_write(int fd, const void* buf, ssize_t n, long long offset_before, bool positional) {
  if (n <= 0) return;
  auto& r = recorder();
  std::lock_guard<std::mutex> lock(r.mutex);
  if (fd == STDOUT_FILENO) return;  // stdout through write(2) is not a reply channel we model
  auto it = r.fd_path.find(fd);
  if (it == r.fd_path.end() || relative(it->second).empty()) return;
  long long offset = offset_before;
  if (!positional && r.fd_append[fd]) offset = static_cast<long long>(lseek(fd, 0, SEEK_CUR)) - n;
  emit("write\t" + std::to_string(inode_of_fd(fd)) + "\t" + std::to_string(offset) + "\t" + hex(buf, static_cast<std::size_t>(n)));
}

bool under_root(int dirfd, const char* path) {
  std::lock_guard<std::mutex> lock(recorder().mutex);
  return !relative(absolute(dirfd, path)).empty();
}

}  // namespace

// The optional mode argument of open(2) and openat(2): read only when the flags say it was passed.
#define GRPO_OPEN_MODE(mode, flags)                                      \
  mode_t mode = 0;                                                       \
  if (((flags) & O_CREAT) != 0 || ((flags) & O_TMPFILE) == O_TMPFILE) { \
    va_list ap;                                                          \
    va_start(ap, flags);                                                 \
    mode = static_cast<mode_t>(va_arg(ap, int));                         \
    va_end(ap);                                                          \
  }

extern "C" {

int open(const char* path, int flags, ...) {
  GRPO_OPEN_MODE(mode, flags);
  return do_openat(AT_FDCWD, path, flags, mode, "open");
}
int open64(const char* path, int flags, ...) {
  GRPO_OPEN_MODE(mode, flags);
  return do_openat(AT_FDCWD, path, flags, mode, "open");
}
int openat(int dirfd, const char* path, int flags, ...) {
  GRPO_OPEN_MODE(mode, flags);
  return do_openat(dirfd, path, flags, mode, "openat");
}
int openat64(int dirfd, const char* path, int flags, ...) {
  GRPO_OPEN_MODE(mode, flags);
  return do_openat(dirfd, path, flags, mode, "openat");
}
int creat(const char* path, mode_t mode) { return do_openat(AT_FDCWD, path, O_CREAT | O_WRONLY | O_TRUNC, mode, "open"); }
int creat64(const char* path, mode_t mode) { return creat(path, mode); }

ssize_t write(int fd, const void* buf, size_t n) {
  static const auto raw = real<write_t>("write");
  if (!active()) return raw(fd, buf, n);
  Inside inside;
  const long long before = static_cast<long long>(lseek(fd, 0, SEEK_CUR));
  const ssize_t got = raw(fd, buf, n);
  record_write(fd, buf, got, before, false);
  return got;
}

ssize_t pwrite(int fd, const void* buf, size_t n, off_t offset) {
  static const auto raw = real<pwrite_t>("pwrite");
  if (!active()) return raw(fd, buf, n, offset);
  Inside inside;
  const ssize_t got = raw(fd, buf, n, offset);
  record_write(fd, buf, got, static_cast<long long>(offset), true);
  return got;
}
ssize_t pwrite64(int fd, const void* buf, size_t n, off_t offset) { return pwrite(fd, buf, n, offset); }

ssize_t writev(int fd, const struct iovec* iov, int count) {
  static const auto raw = real<writev_t>("writev");
  if (!active()) return raw(fd, iov, count);
  Inside inside;
  const long long before = static_cast<long long>(lseek(fd, 0, SEEK_CUR));
  const ssize_t got = raw(fd, iov, count);
  if (got > 0) {  // recorded as the bytes it wrote, in one piece
    std::string bytes;
    for (int i = 0; i < count && bytes.size() < static_cast<std::size_t>(got); ++i)
      bytes.append(static_cast<const char*>(iov[i].iov_base), iov[i].iov_len);
    bytes.resize(static_cast<std::size_t>(got));
    record_write(fd, bytes.data(), got, before, false);
  }
  return got;
}

int ftruncate(int fd, off_t size) {
  static const auto raw = real<ftruncate_t>("ftruncate");
  if (!active()) return raw(fd, size);
  Inside inside;
  const int rc = raw(fd, size);
  auto& r = recorder();
  std::lock_guard<std::mutex> lock(r.mutex);
  auto it = r.fd_path.find(fd);
  if (rc == 0 && it != r.fd_path.end() && !relative(it->second).empty())
    emit("truncate\t" + std::to_string(inode_of_fd(fd)) + "\t" + std::to_string(static_cast<long long>(size)));
  return rc;
}
int ftruncate64(int fd, off_t size) { return ftruncate(fd, size); }

static int do_sync(int fd, const char* name) {
  static const auto raw_fsync = real<fsync_t>("fsync");
  static const auto raw_fdatasync = real<fsync_t>("fdatasync");
  const auto raw = std::strcmp(name, "fsync") == 0 ? raw_fsync : raw_fdatasync;
  if (!active()) return raw(fd);
  Inside inside;
  auto& r = recorder();
  bool mine = false;
  {
    // Recorded before the call: a write that another thread finishes while the sync runs comes
    // after it in the trace, and is not taken as covered (it may not be).
    std::lock_guard<std::mutex> lock(r.mutex);
    auto it = r.fd_path.find(fd);
    mine = it != r.fd_path.end() && !relative(it->second).empty();
    if (mine) emit("sync\t" + std::to_string(inode_of_fd(fd)));
  }
  const int rc = raw(fd);
  if (rc != 0 && mine) {  // a sync that failed covered nothing: the trace cannot be explored
    std::lock_guard<std::mutex> lock(r.mutex);
    emit("unsupported\tfailed sync\tinode " + std::to_string(inode_of_fd(fd)));
  }
  return rc;
}
int fsync(int fd) { return do_sync(fd, "fsync"); }
int fdatasync(int fd) { return do_sync(fd, "fdatasync"); }

int close(int fd) {
  static const auto raw = real<close_t>("close");
  if (recorder().trace >= 0 && fd != recorder().trace) {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    recorder().fd_path.erase(fd);
    recorder().fd_append.erase(fd);
  }
  return raw(fd);
}

int renameat(int olddirfd, const char* from, int newdirfd, const char* to) {
  static const auto raw = real<renameat_t>("renameat");
  if (!active()) return raw(olddirfd, from, newdirfd, to);
  Inside inside;
  std::string a, b;
  {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    a = relative(absolute(olddirfd, from));
    b = relative(absolute(newdirfd, to));
  }
  const int rc = raw(olddirfd, from, newdirfd, to);
  if (rc == 0 && (!a.empty() || !b.empty())) {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    if (a.empty() || b.empty()) emit("unsupported\trename across the root\t" + (a.empty() ? b : a));
    else emit("rename\t" + a + "\t" + b);
  }
  return rc;
}
int rename(const char* from, const char* to) {
  static const auto raw = real<rename_t>("rename");
  if (!active()) return raw(from, to);
  return renameat(AT_FDCWD, from, AT_FDCWD, to);
}

int unlinkat(int dirfd, const char* path, int flags) {
  static const auto raw = real<unlinkat_t>("unlinkat");
  if (!active()) return raw(dirfd, path, flags);
  Inside inside;
  const bool mine = under_root(dirfd, path);
  std::string rel;
  if (mine) {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    rel = relative(absolute(dirfd, path));
  }
  const int rc = raw(dirfd, path, flags);
  if (rc == 0 && mine) {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    emit(std::string((flags & AT_REMOVEDIR) != 0 ? "rmdir" : "unlink") + "\t" + rel);
  }
  return rc;
}
int unlink(const char* path) { return unlinkat(AT_FDCWD, path, 0); }
int rmdir(const char* path) { return unlinkat(AT_FDCWD, path, AT_REMOVEDIR); }
int remove(const char* path) {
  struct stat st {};
  if (lstat(path, &st) == 0 && S_ISDIR(st.st_mode)) return rmdir(path);
  return unlink(path);
}

int mkdirat(int dirfd, const char* path, mode_t mode) {
  static const auto raw = real<mkdirat_t>("mkdirat");
  if (!active()) return raw(dirfd, path, mode);
  Inside inside;
  std::string abs;
  {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    abs = absolute(dirfd, path);
  }
  const int rc = raw(dirfd, path, mode);
  const auto rel = relative(abs);
  if (rc == 0 && !rel.empty()) {
    std::lock_guard<std::mutex> lock(recorder().mutex);
    emit("mkdir\t" + rel + "\t" + std::to_string(inode_of_path(abs)));
  }
  return rc;
}
int mkdir(const char* path, mode_t mode) {
  static const auto raw = real<mkdir_t>("mkdir");
  if (!active()) return raw(path, mode);
  return mkdirat(AT_FDCWD, path, mode);
}

size_t fwrite(const void* data, size_t size, size_t count, FILE* stream) {
  static const auto raw = real<fwrite_t>("fwrite");
  const size_t got = raw(data, size, count, stream);
  if (active() && stream == stdout && got > 0) {
    Inside inside;
    std::lock_guard<std::mutex> lock(recorder().mutex);
    emit("out\t" + hex(data, got * size));
  }
  return got;
}

// Calls the explorer does not model: recorded, so that a trace that needs them is refused.
static void unsupported(const char* call, int dirfd, const char* path) {
  if (!active() || !under_root(dirfd, path)) return;
  Inside inside;
  std::lock_guard<std::mutex> lock(recorder().mutex);
  emit(std::string("unsupported\t") + call + "\t" + relative(absolute(dirfd, path)));
}
int link(const char* from, const char* to) {
  unsupported("link", AT_FDCWD, to);
  return real<path2_t>("link")(from, to);
}
int symlink(const char* target, const char* path) {
  unsupported("symlink", AT_FDCWD, path);
  return real<path2_t>("symlink")(target, path);
}
int truncate(const char* path, off_t size) {
  unsupported("truncate", AT_FDCWD, path);
  return real<truncate_t>("truncate")(path, size);
}

}  // extern "C"
