// The crash-state explorer (tests/crash) on hand-written traces whose crash states are known: it
// finds the classic bugs (a rename before the data it names is synced, a directory never synced)
// and none in the patterns that avoid them.

#include "crash/crash_states.hpp"

#include <doctest/doctest.h>

#include <set>
#include <string>
#include <vector>

using namespace grpo::test::crash;

namespace {

std::string hex(const std::string& s) {
  static const char* d = "0123456789abcdef";
  std::string out;
  for (unsigned char c : s) {
    out.push_back(d[c >> 4]);
    out.push_back(d[c & 15]);
  }
  return out;
}

// Every distinct value of `path` over the crash states ("<absent>" when missing).
std::set<std::string> values_of(const std::string& trace, const std::string& path, Exploration* x = nullptr,
                                std::size_t from = 0) {
  std::set<std::string> values;
  const auto e = explore(parse_trace(trace), [&](const CrashState& s) {
    if (s.crash_point < from) return;
    auto it = s.tree.find(path);
    values.insert(it == s.tree.end() ? "<absent>" : it->second);
  });
  if (x != nullptr) *x = e;
  return values;
}

const std::string kOld = "old contents";
const std::string kNew = "new contents";

// A file with kOld on disk (created, written, synced, its directory synced), then replaced by kNew
// through a temporary file; `steps` says which syncs the replacement makes.
std::string replace_trace(bool sync_tmp, bool sync_dir) {
  std::string t = "root\t1\n";
  t += "open\tf\t2\t1\t0\nwrite\t2\t0\t" + hex(kOld) + "\nsync\t2\nsync\t1\n";
  t += "open\tf.tmp\t3\t1\t0\nwrite\t3\t0\t" + hex(kNew) + "\n";
  if (sync_tmp) t += "sync\t3\n";
  t += "rename\tf.tmp\tf\n";
  if (sync_dir) t += "sync\t1\n";
  t += "out\t" + hex("done\n") + "\n";
  return t;
}

}  // namespace

TEST_CASE("crash states: a rename before its data is synced can leave the file empty or torn") {
  const auto values = values_of(replace_trace(/*sync_tmp=*/false, /*sync_dir=*/true), "f");
  CHECK(values.count(kOld) == 1);
  CHECK(values.count(kNew) == 1);
  CHECK(values.count("") == 1);                                // renamed, no data reached the disk
  CHECK(values.count(std::string(kNew.size(), '\0')) == 1);    // size reached it, the data did not
  CHECK(values.count(kNew.substr(0, kNew.size() / 2)) == 1);   // torn
}

TEST_CASE("crash states: temp file, sync, rename, sync of the directory: old or new, nothing else") {
  Exploration x;
  const auto values = values_of(replace_trace(true, true), "f", &x, /*from=*/4);  // once the old file is on disk
  CHECK(values == std::set<std::string>{kOld, kNew});
  CHECK(x.units == 9);
  CHECK(x.replayed.at("f") == kNew);
  CHECK(x.replayed.count("f.tmp") == 0);
  CHECK(x.unique_states <= x.states_built);
  CHECK(x.replies_before(0).empty());
  CHECK(x.replies_before(x.units) == "done\n");
}

TEST_CASE("crash states: what a sync covered is in every later state; a name in a directory never synced is not") {
  // d/ made, d/f written and synced, but neither d's entry in the root nor f's in d synced.
  const std::string t = "root\t1\nmkdir\td\t5\nopen\td/f\t6\t1\t0\nwrite\t6\t0\t" + hex("abc") + "\nsync\t6\n" +
                        "out\t" + hex("ack\n") + "\n";
  bool lost_after_ack = false;
  explore(parse_trace(t), [&](const CrashState& s) {
    if (s.crash_point == 4 && s.tree.count("d/f") == 0) lost_after_ack = true;
  });
  CHECK(lost_after_ack);  // the ack came after a sync of the file alone: the file can still vanish
  // With both directories synced, every state after the ack has the file whole.
  const std::string synced = "root\t1\nmkdir\td\t5\nopen\td/f\t6\t1\t0\nwrite\t6\t0\t" + hex("abc") +
                             "\nsync\t6\nsync\t5\nsync\t1\nout\t" + hex("ack\n") + "\n";
  int after_ack = 0;
  explore(parse_trace(synced), [&](const CrashState& s) {
    if (s.crash_point < 6) return;
    ++after_ack;
    CHECK(s.tree.count("d/f") == 1);
    if (s.tree.count("d/f")) CHECK(s.tree.at("d/f") == "abc");
  });
  CHECK(after_ack >= 1);
}

TEST_CASE("crash states: appends to a log, a sync and an acknowledgement between them") {
  const std::string t = "root\t1\nopen\tlog\t2\t1\t0\nsync\t1\nwrite\t2\t0\t" + hex("a\n") + "\nsync\t2\nout\t" +
                        hex("ack\n") + "\nwrite\t2\t2\t" + hex("bb\n") + "\n";
  std::set<std::string> values;
  explore(parse_trace(t), [&](const CrashState& s) {
    if (s.replies == "ack\n") values.insert(s.tree.count("log") ? s.tree.at("log") : "<absent>");
  });
  // After the ack "a\n" is in every state; the second append is there, missing, torn or zeros.
  CHECK(values == std::set<std::string>{"a\n", "a\nbb\n", "a\nb", std::string("a\n") + std::string(3, '\0')});
}

TEST_CASE("crash states: a trace the explorer cannot model is refused, naming the line") {
  CHECK_THROWS_WITH(parse_trace("root\t1\nunsupported\tlink\tx\n"),
                    "trace:2: the process made a call the explorer does not model: link x");
  CHECK_THROWS_WITH(parse_trace("root\t1\nwrite\t2\n"), "trace:2: 'write' needs 3 fields");
  CHECK_THROWS_WITH(explore(parse_trace("root\t1\nwrite\t9\t0\t61\n"), [](const CrashState&) {}),
                    "trace:2: inode 9 was never opened under the root");
}
