// Incremental units through a typed module graph: words added, one revoked, the utterance
// committed; stages on their own threads, in order; errors kept, not fatal.

#include <grpo/robot/incremental.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <stdexcept>

using grpo::robot::IncrementalUnit;
using grpo::robot::Update;
using grpo::robot::UpdateType;

namespace {

// Collects the words of an utterance; revoked words drop out; the commit emits the utterance.
class Utterances : public grpo::robot::Module<std::string, std::string> {
 public:
  Utterances() : Module("utterances") {}
  ~Utterances() override { stop(); }

 protected:
  void process(const Update<std::string>& u) override {
    if (u.type == UpdateType::kAdd) words_.push_back(u.unit);
    if (u.type == UpdateType::kRevoke)
      words_.erase(std::remove_if(words_.begin(), words_.end(), [&](const auto& w) { return w.id == u.unit.id; }),
                   words_.end());
    if (u.type == UpdateType::kCommit) {
      if (words_.empty()) throw std::runtime_error("a commit without words");
      std::string text;
      for (const auto& w : words_) text += (text.empty() ? "" : " ") + w.payload;
      words_.clear();
      emit_committed(text, u.unit.id);
    }
  }

 private:
  std::vector<IncrementalUnit<std::string>> words_;
};

// Counts the characters of each committed utterance (another payload type downstream).
class Lengths : public grpo::robot::Module<std::string, std::size_t> {
 public:
  Lengths() : Module("lengths") {}
  ~Lengths() override { stop(); }

 protected:
  void process(const Update<std::string>& u) override {
    if (u.type == UpdateType::kCommit) emit_committed(u.unit.payload.size(), u.unit.id);
  }
};

}  // namespace

TEST_CASE("incremental units: words in, one revoked, the committed utterance out, through two threaded stages") {
  grpo::robot::Source<std::string> asr("asr");
  Utterances utterances;
  Lengths lengths;
  std::vector<Update<std::string>> said;
  std::vector<Update<std::size_t>> sizes;
  grpo::robot::CallbackSink<std::string> said_sink([&](const Update<std::string>& u) { said.push_back(u); });
  grpo::robot::CallbackSink<std::size_t> size_sink([&](const Update<std::size_t>& u) { sizes.push_back(u); });
  asr.subscribe(utterances);
  utterances.subscribe(said_sink);
  utterances.subscribe(lengths);
  lengths.subscribe(size_sink);
  utterances.start();
  lengths.start();

  const auto hello = asr.add("hello");
  const auto rubbish = asr.add("rubbish");
  const auto robot = asr.add("robot");
  CHECK(robot.previous == rubbish.id);
  CHECK(rubbish.previous == hello.id);
  CHECK(robot.creator == "asr");
  asr.emit(UpdateType::kRevoke, rubbish);
  asr.emit(UpdateType::kCommit, robot);
  for (int i = 0; i < 100; ++i) asr.add("w" + std::to_string(i));
  asr.emit(UpdateType::kCommit, asr.create("end"));
  utterances.drain();
  lengths.drain();

  REQUIRE(said.size() == 4);  // two utterances, each added then committed
  CHECK(said[0].type == UpdateType::kAdd);
  CHECK(said[1].type == UpdateType::kCommit);
  CHECK(said[1].unit.committed);
  CHECK(said[1].unit.payload == "hello robot");
  CHECK(said[1].unit.grounded_in != 0);
  CHECK(said[1].unit.creator == "utterances");
  CHECK(said[3].unit.payload.rfind("w0 w1 w2", 0) == 0);
  CHECK(said[3].unit.previous == said[1].unit.id);
  REQUIRE(sizes.size() == 4);
  CHECK(sizes[1].unit.payload == std::string("hello robot").size());
  CHECK(sizes[1].unit.grounded_in == said[1].unit.id);

  // A stage that throws keeps the error and goes on.
  asr.emit(UpdateType::kCommit, asr.create("x"));
  asr.add("again");
  asr.emit(UpdateType::kCommit, asr.create("y"));
  utterances.drain();
  REQUIRE(utterances.errors().size() == 1);
  CHECK(utterances.errors()[0] == "module utterances: a commit without words");
  lengths.drain();
  CHECK(said.back().unit.payload == "again");
  utterances.stop();
  lengths.stop();
  utterances.stop();  // idempotent
  // Not running: drain returns at once (nothing would process what is queued).
  asr.add("late");
  utterances.drain();
  CHECK(said.back().unit.payload == "again");
  // Restarted, it processes what was queued; destroyed while running, the derived destructor stops it.
  utterances.start();
  asr.emit(UpdateType::kCommit, asr.create("z"));
  utterances.drain();
  CHECK(said.back().unit.payload == "late");
}

TEST_CASE("incremental units: a module destroyed while running is stopped by its derived destructor, processing its queue") {
  std::vector<std::string> out;
  grpo::robot::CallbackSink<std::string> sink([&](const Update<std::string>& u) {
    if (u.type == UpdateType::kCommit) out.push_back(u.unit.payload);
  });
  grpo::robot::Source<std::string> asr("asr");
  {
    Utterances u;
    asr.subscribe(u);
    u.subscribe(sink);
    u.start();
    asr.add("bye");
    asr.emit(UpdateType::kCommit, asr.create("end"));
  }  // ~Utterances: stop() processes the queue first
  REQUIRE(out.size() == 1);
  CHECK(out[0] == "bye");
}
