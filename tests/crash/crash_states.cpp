#include "crash/crash_states.hpp"

#include <algorithm>
#include <fstream>
#include <iterator>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>

namespace grpo::test::crash {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> split_tabs(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const auto tab = line.find('\t', start);
    out.push_back(line.substr(start, tab == std::string::npos ? std::string::npos : tab - start));
    if (tab == std::string::npos) return out;
    start = tab + 1;
  }
}

std::string unhex(const std::string& hex, std::size_t line) {
  if (hex.size() % 2 != 0) throw std::runtime_error("trace:" + std::to_string(line) + ": odd hex length");
  auto digit = [&](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    throw std::runtime_error("trace:" + std::to_string(line) + ": bad hex digit");
  };
  std::string out(hex.size() / 2, '\0');
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<char>(digit(hex[2 * i]) * 16 + digit(hex[2 * i + 1]));
  return out;
}

// ---- the units: each operation as the namespace and content events it makes

struct Event {
  enum class Kind { kSet, kRemove, kWrite, kTruncate } kind;
  int dir = -1;          // kSet, kRemove
  std::string name;      // kSet, kRemove
  int object = -1;       // kSet (the object named), kWrite, kTruncate
  std::int64_t offset = 0, size = 0;
  const std::string* bytes = nullptr;
};

struct Unit {
  std::vector<Event> events;
  int synced = -1;  // a sync: the object it syncs (no events)
  bool boundary = false;  // a rename or removal: what is on disk may change here
  std::string label;
};

class Namespace {
 public:
  Namespace() { dirs_.push_back(true); entries_.emplace_back(); }
  int add(bool dir) {
    dirs_.push_back(dir);
    entries_.emplace_back();
    return static_cast<int>(dirs_.size()) - 1;
  }
  bool is_dir(int object) const { return dirs_[static_cast<std::size_t>(object)]; }
  std::size_t size() const { return dirs_.size(); }
  std::map<std::string, int>& entries(int dir) { return entries_[static_cast<std::size_t>(dir)]; }
  // The object a path names, or -1.
  int find(const std::string& path) {
    if (path == ".") return 0;
    int at = 0;
    std::size_t start = 0;
    for (;;) {
      const auto slash = path.find('/', start);
      const auto part = path.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
      auto& e = entries(at);
      auto it = e.find(part);
      if (it == e.end()) return -1;
      at = it->second;
      if (slash == std::string::npos) return at;
      if (!is_dir(at)) return -1;
      start = slash + 1;
    }
  }
  // (directory, name) of a path whose directory exists.
  std::pair<int, std::string> parent(const std::string& path, std::size_t line) {
    const auto slash = path.rfind('/');
    const int dir = slash == std::string::npos ? 0 : find(path.substr(0, slash));
    if (dir < 0 || !is_dir(dir)) throw std::runtime_error("trace:" + std::to_string(line) + ": no directory for " + path);
    return {dir, slash == std::string::npos ? path : path.substr(slash + 1)};
  }

 private:
  std::vector<bool> dirs_;
  std::vector<std::map<std::string, int>> entries_;
};

struct Units {
  std::vector<Unit> units;
  std::vector<std::pair<std::size_t, std::string>> replies;
  Namespace objects;  // the namespace after every unit (object kinds for materialising)
};

Units to_units(const std::vector<Op>& ops) {
  Units u;
  auto& ns = u.objects;
  std::map<std::int64_t, int> by_inode;
  std::size_t line = 0;
  auto object_of = [&](std::int64_t inode) {
    auto it = by_inode.find(inode);
    if (it == by_inode.end())
      throw std::runtime_error("trace:" + std::to_string(line) + ": inode " + std::to_string(inode) + " was never opened under the root");
    return it->second;
  };
  auto set = [&](Unit& unit, int dir, const std::string& name, int object) {
    unit.events.push_back({Event::Kind::kSet, dir, name, object});
    ns.entries(dir)[name] = object;
  };
  auto remove = [&](Unit& unit, int dir, const std::string& name) {
    unit.events.push_back({Event::Kind::kRemove, dir, name});
    ns.entries(dir).erase(name);
  };
  for (const auto& op : ops) {
    ++line;
    Unit unit;
    switch (op.kind) {
      case Op::Kind::kRoot:
        by_inode[op.inode] = 0;
        continue;
      case Op::Kind::kOut:
        u.replies.emplace_back(u.units.size(), op.bytes);
        continue;
      case Op::Kind::kOpen: {
        if (op.created) {
          const int object = ns.add(false);
          by_inode[op.inode] = object;
          const auto [dir, name] = ns.parent(op.path, line);
          set(unit, dir, name, object);
          unit.label = "create " + op.path;
        } else {
          const int object = ns.find(op.path);
          if (object < 0) throw std::runtime_error("trace:" + std::to_string(line) + ": opened " + op.path + ", which does not exist");
          by_inode[op.inode] = object;
          if (!op.truncated) continue;
          unit.events.push_back({Event::Kind::kTruncate, -1, "", object, 0, 0});
          unit.label = "truncate " + op.path + " (O_TRUNC)";
        }
        break;
      }
      case Op::Kind::kMkdir: {
        const int object = ns.add(true);
        by_inode[op.inode] = object;
        const auto [dir, name] = ns.parent(op.path, line);
        set(unit, dir, name, object);
        unit.label = "mkdir " + op.path;
        break;
      }
      case Op::Kind::kWrite:
        unit.events.push_back({Event::Kind::kWrite, -1, "", object_of(op.inode), op.offset, 0, &op.bytes});
        unit.label = "write inode " + std::to_string(op.inode) + " @" + std::to_string(op.offset) + " (" +
                     std::to_string(op.bytes.size()) + " B)";
        break;
      case Op::Kind::kTruncate:
        unit.events.push_back({Event::Kind::kTruncate, -1, "", object_of(op.inode), 0, op.size});
        unit.label = "truncate inode " + std::to_string(op.inode) + " to " + std::to_string(op.size);
        break;
      case Op::Kind::kSync:
        unit.synced = object_of(op.inode);
        unit.label = "sync inode " + std::to_string(op.inode);
        break;
      case Op::Kind::kRename: {
        const int object = ns.find(op.path);
        if (object < 0) throw std::runtime_error("trace:" + std::to_string(line) + ": renamed " + op.path + ", which does not exist");
        const auto [from_dir, from_name] = ns.parent(op.path, line);
        const auto [to_dir, to_name] = ns.parent(op.to, line);
        remove(unit, from_dir, from_name);
        set(unit, to_dir, to_name, object);
        unit.boundary = true;
        unit.label = "rename " + op.path + " -> " + op.to;
        break;
      }
      case Op::Kind::kUnlink:
      case Op::Kind::kRmdir: {
        const auto [dir, name] = ns.parent(op.path, line);
        remove(unit, dir, name);
        unit.boundary = true;
        unit.label = (op.kind == Op::Kind::kUnlink ? "unlink " : "rmdir ") + op.path;
        break;
      }
    }
    u.units.push_back(std::move(unit));
  }
  return u;
}

// The first sync after unit i that covers it (SIZE_MAX when none does).
std::vector<std::size_t> covered_at(const std::vector<Unit>& units) {
  std::map<int, std::vector<std::size_t>> syncs;  // object -> sync units, in order
  for (std::size_t i = 0; i < units.size(); ++i)
    if (units[i].synced >= 0) syncs[units[i].synced].push_back(i);
  std::vector<std::size_t> out(units.size(), SIZE_MAX);
  for (std::size_t i = 0; i < units.size(); ++i) {
    if (units[i].synced >= 0) continue;
    std::size_t at = 0;
    for (const auto& e : units[i].events) {
      const int target = (e.kind == Event::Kind::kSet || e.kind == Event::Kind::kRemove) ? e.dir : e.object;
      auto it = syncs.find(target);
      std::size_t first = SIZE_MAX;
      if (it != syncs.end()) {
        auto s = std::upper_bound(it->second.begin(), it->second.end(), i);
        if (s != it->second.end()) first = *s;
      }
      at = std::max(at, first);
    }
    out[i] = at;
  }
  return out;
}

enum class Tear { kNone, kPrefix, kZeros };

Tree apply(const Units& u, const std::vector<bool>& included, std::size_t torn_unit, Tear tear) {
  std::vector<std::map<std::string, int>> entries(u.objects.size());  // never resized: walk() holds references
  std::map<int, std::string> content;
  auto dir_entries = [&](int dir) -> std::map<std::string, int>& { return entries[static_cast<std::size_t>(dir)]; };
  for (std::size_t i = 0; i < u.units.size(); ++i) {
    if (!included[i]) continue;
    for (const auto& e : u.units[i].events) {
      switch (e.kind) {
        case Event::Kind::kSet: dir_entries(e.dir)[e.name] = e.object; break;
        case Event::Kind::kRemove: dir_entries(e.dir).erase(e.name); break;
        case Event::Kind::kTruncate: content[e.object].resize(static_cast<std::size_t>(e.size), '\0'); break;
        case Event::Kind::kWrite: {
          std::string bytes = *e.bytes;
          if (i == torn_unit && tear == Tear::kPrefix) bytes.resize(bytes.size() / 2);
          if (i == torn_unit && tear == Tear::kZeros) bytes.assign(bytes.size(), '\0');
          auto& c = content[e.object];
          const auto end = static_cast<std::size_t>(e.offset) + bytes.size();
          if (c.size() < end) c.resize(end, '\0');
          std::copy(bytes.begin(), bytes.end(), c.begin() + e.offset);
          break;
        }
      }
    }
  }
  Tree tree;
  std::function<void(int, const std::string&)> walk = [&](int dir, const std::string& prefix) {
    for (const auto& [name, object] : dir_entries(dir)) {
      const auto path = prefix.empty() ? name : prefix + "/" + name;
      if (u.objects.is_dir(object)) {
        tree[path + "/"] = "";
        walk(object, path);
      } else {
        tree[path] = content[object];
      }
    }
  };
  walk(0, "");
  return tree;
}

std::size_t tree_hash(const Tree& tree) {
  std::size_t h = 1469598103934665603ull;
  std::hash<std::string> hs;
  for (const auto& [path, bytes] : tree) {
    h = (h ^ hs(path)) * 1099511628211ull;
    h = (h ^ hs(bytes)) * 1099511628211ull;
  }
  return h;
}

}  // namespace

std::vector<Op> parse_trace(const std::string& text) {
  std::vector<Op> ops;
  std::istringstream in(text);
  std::size_t line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    if (line.empty()) continue;
    const auto f = split_tabs(line);
    auto need = [&](std::size_t n) {
      if (f.size() != n)
        throw std::runtime_error("trace:" + std::to_string(line_no) + ": '" + f[0] + "' needs " + std::to_string(n - 1) + " fields");
    };
    auto number = [&](const std::string& s) { return static_cast<std::int64_t>(std::stoll(s)); };
    Op op;
    const auto& kind = f[0];
    if (kind == "root") {
      need(2);
      op.kind = Op::Kind::kRoot;
      op.inode = number(f[1]);
    } else if (kind == "open") {
      need(5);
      op.kind = Op::Kind::kOpen;
      op.path = f[1];
      op.inode = number(f[2]);
      op.created = f[3] == "1";
      op.truncated = f[4] == "1";
    } else if (kind == "mkdir") {
      need(3);
      op.kind = Op::Kind::kMkdir;
      op.path = f[1];
      op.inode = number(f[2]);
    } else if (kind == "write") {
      need(4);
      op.kind = Op::Kind::kWrite;
      op.inode = number(f[1]);
      op.offset = number(f[2]);
      op.bytes = unhex(f[3], line_no);
    } else if (kind == "truncate") {
      need(3);
      op.kind = Op::Kind::kTruncate;
      op.inode = number(f[1]);
      op.size = number(f[2]);
    } else if (kind == "sync") {
      need(2);
      op.kind = Op::Kind::kSync;
      op.inode = number(f[1]);
    } else if (kind == "rename") {
      need(3);
      op.kind = Op::Kind::kRename;
      op.path = f[1];
      op.to = f[2];
    } else if (kind == "unlink" || kind == "rmdir") {
      need(2);
      op.kind = kind == "unlink" ? Op::Kind::kUnlink : Op::Kind::kRmdir;
      op.path = f[1];
    } else if (kind == "out") {
      need(2);
      op.kind = Op::Kind::kOut;
      op.bytes = unhex(f[1], line_no);
    } else if (kind == "unsupported") {
      throw std::runtime_error("trace:" + std::to_string(line_no) + ": the process made a call the explorer does not model: " +
                               (f.size() > 1 ? f[1] : "") + " " + (f.size() > 2 ? f[2] : ""));
    } else {
      throw std::runtime_error("trace:" + std::to_string(line_no) + ": unknown operation '" + kind + "'");
    }
    ops.push_back(std::move(op));
  }
  return ops;
}

Tree read_tree(const fs::path& dir) {
  Tree tree;
  for (auto it = fs::recursive_directory_iterator(dir); it != fs::recursive_directory_iterator(); ++it) {
    const auto rel = fs::relative(it->path(), dir).string();
    if (it->is_directory()) {
      tree[rel + "/"] = "";
    } else if (it->is_regular_file()) {
      std::ifstream in(it->path(), std::ios::binary);
      tree[rel] = std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    }
  }
  return tree;
}

void write_tree(const Tree& tree, const fs::path& dir) {
  for (const auto& [path, bytes] : tree) {  // a directory's "x/" sorts before its "x/..." entries
    if (!path.empty() && path.back() == '/') {
      fs::create_directories(dir / path.substr(0, path.size() - 1));
      continue;
    }
    fs::create_directories((dir / path).parent_path());
    std::ofstream out(dir / path, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) throw std::runtime_error("cannot write the crash state's file " + (dir / path).string());
  }
}

std::string Exploration::replies_before(std::size_t crash_point) const {
  std::string out;
  for (const auto& [at, bytes] : replies)
    if (at <= crash_point) out += bytes;
  return out;
}

Exploration explore(const std::vector<Op>& ops, const std::function<void(const CrashState&)>& check) {
  const Units u = to_units(ops);
  const auto covered = covered_at(u.units);
  const std::size_t n = u.units.size();
  Exploration x;
  x.units = n;
  x.replies = u.replies;
  x.replayed = apply(u, std::vector<bool>(n, true), SIZE_MAX, Tear::kNone);

  std::set<std::size_t> points{0, n};
  for (std::size_t i = 0; i < n; ++i) {
    if (u.units[i].synced >= 0) {
      points.insert(i);
      points.insert(i + 1);
    }
    if (u.units[i].boundary) points.insert(i + 1);
  }
  for (const auto& r : u.replies) points.insert(r.first);
  x.crash_points = points.size();

  // A tree is checked once per set of replies before it: the same files after more replies must
  // keep more promises.
  std::set<std::pair<std::size_t, std::size_t>> seen;  // (tree hash, replies before the crash)
  auto offer = [&](std::size_t k, const std::vector<bool>& included, std::size_t torn, Tear tear, std::string how) {
    ++x.states_built;
    CrashState s{k, std::move(how), apply(u, included, torn, tear), x.replies_before(k)};
    const auto replies = static_cast<std::size_t>(std::count_if(
        u.replies.begin(), u.replies.end(), [&](const auto& r) { return r.first <= k; }));
    if (!seen.insert({tree_hash(s.tree), replies}).second) return;
    ++x.unique_states;
    check(s);
  };
  for (const std::size_t k : points) {
    std::vector<bool> all(n, false), synced(n, false);
    std::vector<std::size_t> loose;  // before k, not covered by a sync before k
    for (std::size_t i = 0; i < k; ++i) {
      if (u.units[i].synced >= 0) continue;
      all[i] = true;
      if (covered[i] < k) synced[i] = true;
      else loose.push_back(i);
    }
    offer(k, all, SIZE_MAX, Tear::kNone, "everything before the crash");
    offer(k, synced, SIZE_MAX, Tear::kNone, "only what was synced");
    auto prefix = synced;
    for (const std::size_t j : loose) {
      const auto& label = u.units[j].label;
      auto without = all;
      without[j] = false;
      offer(k, without, SIZE_MAX, Tear::kNone, "everything but #" + std::to_string(j) + " (" + label + ")");
      prefix[j] = true;
      offer(k, prefix, SIZE_MAX, Tear::kNone, "what was synced and the unsynced up to #" + std::to_string(j) + " (" + label + ")");
      const auto& events = u.units[j].events;
      if (events.size() == 1 && events[0].kind == Event::Kind::kWrite && events[0].bytes->size() >= 2) {
        offer(k, all, j, Tear::kPrefix, "everything, #" + std::to_string(j) + " (" + label + ") torn to its first half");
        offer(k, all, j, Tear::kZeros, "everything, #" + std::to_string(j) + " (" + label + ") as zeros");
      }
    }
  }
  return x;
}

}  // namespace grpo::test::crash
