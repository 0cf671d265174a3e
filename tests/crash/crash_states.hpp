#pragma once
// Crash-state exploration in the spirit of ALICE (Pillai et al., OSDI 2014): from a trace of the
// file-system operations a process made (tests/crash/fs_recorder.cpp), build every on-disk state
// that a crash (a power cut: the page cache lost) may leave under POSIX, so that the real loader can
// be run on each. Torch-free; docs/reliability.md "Crash states".
//
// The model. Every operation is one unit that reaches the disk whole or not at all (a rename is
// atomic), except that a write may reach it torn (a prefix, or its length in zeros). A unit before
// the crash is certainly on disk when a later sync before the crash covers it: a sync of a file
// covers that file's earlier writes and truncations, a sync of a directory the earlier creations,
// renames and removals of names in it. Nothing else is ordered: any unit not covered may be lost,
// independently of the others (a name whose directory never reached the disk is lost with it).
//
// The states built for a crash before unit k (only at the points where what is on disk can
// change: just before and just after each sync, rename, removal and reply):
//   - everything before k (what a killed process leaves);
//   - only what is certainly on disk;
//   - everything but one uncovered unit, for each such unit;
//   - what is certainly on disk plus the uncovered units up to one of them, for each;
//   - everything with one uncovered write torn, both ways, for each.
// States are deduplicated before they are checked: a tree once per set of replies written before it.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace grpo::test::crash {

/// One recorded operation (see fs_recorder.cpp for the trace's lines).
struct Op {
  enum class Kind { kRoot, kOpen, kMkdir, kWrite, kTruncate, kSync, kRename, kUnlink, kRmdir, kOut };
  Kind kind = Kind::kOut;
  std::string path, to;        // relative to the root (open, mkdir, rename, unlink, rmdir)
  std::int64_t inode = -1;     // root, open, mkdir, write, truncate, sync
  std::int64_t offset = 0;     // write
  std::int64_t size = 0;       // truncate
  bool created = false, truncated = false;  // open
  std::string bytes;           // write, out
};

/// Parses a trace; throws std::runtime_error "trace:LINE: ..." for a malformed or `unsupported` line.
std::vector<Op> parse_trace(const std::string& text);

/// A directory tree as files: relative path -> bytes; directories as "path/" -> "".
using Tree = std::map<std::string, std::string>;

/// Reads the tree under `dir` (regular files and directories) into a Tree.
Tree read_tree(const std::filesystem::path& dir);
/// Creates the tree under `dir` (which must exist and be empty).
void write_tree(const Tree& tree, const std::filesystem::path& dir);

/// One crash state: the tree it leaves, and where and how it was made.
struct CrashState {
  std::size_t crash_point = 0;  // units before the crash
  std::string how;              // "everything before the crash", "only what was synced", ...
  Tree tree;
  std::string replies;          // what the process had written to stdout before the crash
};

struct Exploration {
  std::size_t units = 0;            // recorded operations (without the replies)
  std::size_t crash_points = 0;     // points at which states were built
  std::size_t states_built = 0;     // before deduplication
  std::size_t unique_states = 0;    // distinct (tree, replies before it), each given to the check once
  Tree replayed;                    // every unit applied: must equal what the process left
  /// The replies (stdout bytes) written before each unit: (units before it, bytes).
  std::vector<std::pair<std::size_t, std::string>> replies;
  /// Everything the process had written to stdout before crash point `crash_point`.
  std::string replies_before(std::size_t crash_point) const;
};

/// Builds the crash states of a trace (see the file comment) and calls `check` once for each
/// distinct tree, with the first way it was made. Throws std::runtime_error for a trace whose
/// operations do not fit together (a write to a file never opened under the root, ...).
Exploration explore(const std::vector<Op>& ops, const std::function<void(const CrashState&)>& check);

}  // namespace grpo::test::crash
