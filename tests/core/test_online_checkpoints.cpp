// The numbered checkpoint directories of an online state directory and load_newest().

#include "test_util.hpp"

#include <grpo/online/checkpoint_store.hpp>

#include <doctest/doctest.h>

#include <algorithm>

using namespace grpo::online;
using grpo::test::error_of;
using grpo::test::read_file;
using grpo::test::TempDir;
using grpo::test::write_file;
namespace fs = std::filesystem;

namespace {

// The names in `dir`, sorted.
std::vector<std::string> names_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::vector<std::int64_t> numbers_of(const std::vector<CheckpointStore::Entry>& entries) {
  std::vector<std::int64_t> numbers;
  for (const auto& e : entries) numbers.push_back(e.number);
  return numbers;
}

// Writes one checkpoint holding `payload` in model.txt, committed.
void save(CheckpointStore& store, std::int64_t n, const std::string& payload) {
  const fs::path dir = store.begin(n);
  write_file(dir / "model.txt", payload);
  fs::create_directory(dir / "adapters");
  write_file(dir / "adapters" / "a.bin", payload + "-adapter");
  store.commit(n);
}

using Strings = std::vector<std::string>;
using Numbers = std::vector<std::int64_t>;

}  // namespace

TEST_SUITE("online") {

TEST_CASE("online checkpoints: directory names") {
  CHECK(CheckpointStore::dir_name(1) == "checkpoint-000001");
  CHECK(CheckpointStore::dir_name(5) == "checkpoint-000005");
  CHECK(CheckpointStore::dir_name(999999) == "checkpoint-999999");
  CHECK(CheckpointStore::dir_name(1234567) == "checkpoint-1234567");
  CHECK_THROWS_AS(CheckpointStore::dir_name(0), std::invalid_argument);
  CHECK_THROWS_AS(CheckpointStore::dir_name(-3), std::invalid_argument);
}

TEST_CASE("online checkpoints: begin/commit keeps exactly the two newest, CURRENT names the newest") {
  TempDir tmp;
  const fs::path state = tmp / "state";  // created by the store
  CheckpointStore store(state.string());
  CHECK(fs::is_directory(state));
  CHECK(store.current() == 0);
  CHECK(store.candidates().empty());
  CHECK(store.next_number() == 1);

  const std::string path = store.begin(1);
  CHECK(path == (state / "checkpoint-000001").string());
  CHECK(fs::is_directory(path));
  CHECK(fs::is_empty(path));
  CHECK(store.current() == 0);  // not committed yet
  CHECK_FALSE(fs::exists(state / "CURRENT"));
  write_file(fs::path(path) / "model.txt", "one");
  store.commit(1);
  CHECK(read_file(state / "CURRENT") == "checkpoint-000001\n");
  CHECK(store.current() == 1);
  CHECK(names_in(state) == Strings{"CURRENT", "checkpoint-000001"});

  save(store, 2, "two");
  CHECK(names_in(state) == Strings{"CURRENT", "checkpoint-000001", "checkpoint-000002"});
  for (std::int64_t n = 3; n <= 6; ++n) {
    CAPTURE(n);
    save(store, n, "payload " + std::to_string(n));
    CHECK(read_file(state / "CURRENT") == CheckpointStore::dir_name(n) + "\n");
    CHECK(store.current() == n);
    CHECK(names_in(state) == Strings{"CURRENT", CheckpointStore::dir_name(n - 1), CheckpointStore::dir_name(n)});
    CHECK(numbers_of(store.candidates()) == Numbers{n, n - 1});
  }
  CHECK(read_file(state / "checkpoint-000006" / "model.txt") == "payload 6");
  CHECK(read_file(state / "checkpoint-000006" / "adapters" / "a.bin") == "payload 6-adapter");
  CHECK(read_file(state / "checkpoint-000005" / "model.txt") == "payload 5");
  const auto c = store.candidates();
  CHECK(c[0].path == (state / "checkpoint-000006").string());
  CHECK(store.next_number() == 7);
}

TEST_CASE("online checkpoints: a leftover above CURRENT is not a candidate and goes at the next commit") {
  TempDir tmp;
  CheckpointStore store(tmp.path().string());
  save(store, 1, "one");
  save(store, 2, "two");
  // A crash between begin(3) and commit(3):
  write_file(fs::path(store.begin(3)) / "model.txt", "partial");
  CHECK(store.current() == 2);
  CHECK(numbers_of(store.candidates()) == Numbers{2, 1});
  CHECK(store.next_number() == 4);

  SUBCASE("beginning the same number again starts from an empty directory") {
    const fs::path again = store.begin(3);
    CHECK(fs::is_empty(again));
    write_file(again / "model.txt", "three");
    store.commit(3);
    CHECK(names_in(tmp.path()) == Strings{"CURRENT", "checkpoint-000002", "checkpoint-000003"});
    CHECK(read_file(again / "model.txt") == "three");
  }
  SUBCASE("committing a higher number removes the leftover") {
    save(store, 4, "four");
    CHECK(names_in(tmp.path()) == Strings{"CURRENT", "checkpoint-000002", "checkpoint-000004"});
    CHECK(numbers_of(store.candidates()) == Numbers{4, 2});
  }
}

TEST_CASE("online checkpoints: committed checkpoints are protected from begin and commit") {
  TempDir tmp;
  CheckpointStore store(tmp.path().string());
  save(store, 1, "one");
  save(store, 2, "two");
  CHECK(error_of([&] { store.begin(2); }).find("not newer than the current checkpoint 2") != std::string::npos);
  CHECK_THROWS_AS(store.begin(1), std::invalid_argument);
  CHECK_THROWS_AS(store.begin(0), std::invalid_argument);
  CHECK(read_file(tmp / "checkpoint-000002" / "model.txt") == "two");  // untouched
  CHECK_THROWS_AS(store.commit(1), std::invalid_argument);
  CHECK(error_of([&] { store.commit(9); }).find((tmp / "checkpoint-000009").string()) != std::string::npos);
  CHECK(store.current() == 2);
  // Committing the current one again is harmless.
  store.commit(2);
  CHECK(names_in(tmp.path()) == Strings{"CURRENT", "checkpoint-000001", "checkpoint-000002"});
}

TEST_CASE("online checkpoints: a damaged or missing CURRENT falls back to the numbered directories") {
  TempDir tmp;
  CheckpointStore store(tmp.path().string());
  save(store, 4, "four");
  save(store, 5, "five");
  write_file(fs::path(store.begin(6)) / "model.txt", "partial");  // leftover above CURRENT
  CHECK(numbers_of(store.candidates()) == Numbers{5, 4});

  for (const std::string& bad : {std::string("garbage"), std::string(""), std::string("checkpoint-5\n"),
                                 std::string("checkpoint-00000x\n"), std::string("checkpoint-000000\n")}) {
    CAPTURE(bad);
    write_file(tmp / "CURRENT", bad);
    CHECK(store.current() == 0);
    CHECK(numbers_of(store.candidates()) == Numbers{6, 5, 4});
  }
  fs::remove(tmp / "CURRENT");
  CHECK(store.current() == 0);
  CHECK(numbers_of(store.candidates()) == Numbers{6, 5, 4});

  write_file(tmp / "CURRENT", "checkpoint-000009\n");  // names a missing directory
  CHECK(store.current() == 9);
  CHECK(numbers_of(store.candidates()) == Numbers{6, 5, 4});
  CHECK(store.next_number() == 10);

  write_file(tmp / "CURRENT", "  checkpoint-000005 \r\n");  // whitespace is tolerated
  CHECK(store.current() == 5);
  CHECK(numbers_of(store.candidates()) == Numbers{5, 4});

  // With CURRENT unusable, a commit keeps the new checkpoint and the newest one below it.
  write_file(tmp / "CURRENT", "garbage");
  save(store, 7, "seven");
  CHECK(names_in(tmp.path()) == Strings{"CURRENT", "checkpoint-000006", "checkpoint-000007"});
}

TEST_CASE("online checkpoints: foreign names are ignored and never removed") {
  TempDir tmp;
  write_file(tmp / "log.jsonl", "{}\n");
  write_file(tmp / "checkpoint-000003", "a file, not a directory");
  for (const char* name : {"checkpoint-5", "checkpoint-0000007", "checkpoint-abc", "checkpoint-000000", "other"})
    fs::create_directory(tmp / name);
  CheckpointStore store(tmp.path().string());
  CHECK(store.candidates().empty());
  save(store, 1, "one");
  save(store, 2, "two");
  save(store, 4, "four");
  save(store, 5, "five");
  CHECK(names_in(tmp.path()) == Strings{"CURRENT", "checkpoint-000000", "checkpoint-0000007", "checkpoint-000003",
                                        "checkpoint-000004", "checkpoint-000005", "checkpoint-5", "checkpoint-abc",
                                        "log.jsonl", "other"});
  CHECK(read_file(tmp / "log.jsonl") == "{}\n");
  CHECK(numbers_of(store.candidates()) == Numbers{5, 4});
}

TEST_CASE("online checkpoints: load_newest skips a candidate whose loader throws") {
  TempDir tmp;
  CheckpointStore store(tmp.path().string());
  auto load = [](const CheckpointStore::Entry& e) -> std::string {
    const std::string text = read_file(fs::path(e.path) / "model.txt");
    if (text == "damaged") throw std::runtime_error("model.txt is damaged");
    return text;
  };

  auto none = load_newest<std::string>(store, load);
  CHECK_FALSE(none.value.has_value());
  CHECK(none.failures.empty());

  save(store, 5, "five");
  save(store, 6, "damaged");
  auto attempt = load_newest<std::string>(store, load);
  REQUIRE(attempt.value.has_value());
  CHECK(*attempt.value == "five");
  CHECK(attempt.entry.number == 5);
  CHECK(attempt.entry.path == (tmp / "checkpoint-000005").string());
  CHECK(attempt.failures == Strings{"checkpoint-000006: model.txt is damaged"});

  write_file(tmp / "checkpoint-000005" / "model.txt", "damaged");
  auto failed = load_newest<std::string>(store, load);
  CHECK_FALSE(failed.value.has_value());
  CHECK(failed.failures ==
        Strings{"checkpoint-000006: model.txt is damaged", "checkpoint-000005: model.txt is damaged"});

  // The first good candidate wins; later ones are not tried.
  write_file(tmp / "checkpoint-000006" / "model.txt", "six");
  int calls = 0;
  auto first = load_newest<int>(store, [&](const CheckpointStore::Entry& e) {
    ++calls;
    return static_cast<int>(e.number);
  });
  CHECK(first.value == std::optional<int>(6));
  CHECK(first.failures.empty());
  CHECK(calls == 1);
}

}  // TEST_SUITE
