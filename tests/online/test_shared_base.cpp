// Managers sharing one copy of the base (grpo/online/shared_base.hpp): they decide and learn
// exactly as managers that loaded their own, and one's updates never reach another.

#include "online/online_test_util.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/online/shared_base.hpp>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

using grpo::online::EmotionManager;
using grpo::online::OnlineOptions;
using grpo::online::SharedBase;
using grpo::test::TempDir;

namespace {

const std::vector<std::pair<std::string, std::string>> kProbes = {
    {"Look at my drawing!", "Wow, what a colourful rainbow!"},
    {"My dog ran away this morning.", "Oh no, I hope we find him soon."},
    {"Why is the sky blue?", "Hmm, that is a puzzling question."},
};

std::vector<std::vector<double>> probe(EmotionManager& m) {
  std::vector<std::vector<double>> out;
  for (const auto& [human, robot] : kProbes) out.push_back(m.decide(human, robot).probs);
  return out;
}

double max_diff(const std::vector<std::vector<double>>& a, const std::vector<std::vector<double>>& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t k = 0; k < a[i].size(); ++k) d = std::max(d, std::abs(a[i][k] - b[i][k]));
  return d;
}

// The same turns and answers for `m` every time: approve when the shown emotion is the label's.
void answer_turns(EmotionManager& m, int n) {
  static const auto records = grpo::test::split_records("grpo");
  const auto labels = grpo::data::LabelSet::paper_default();
  for (int i = 0; i < n; ++i) {
    const auto& r = records[static_cast<std::size_t>(i) % records.size()];
    const auto d = m.decide(r.at("human").get<std::string>(), r.at("robot").get<std::string>());
    m.feedback(d.id, d.emotion_index == labels.index_of(r.at("emotion").get<std::string>()));
  }
}

OnlineOptions options_for(const std::filesystem::path& state, const std::string& kernels = "auto") {
  auto o = grpo::test::model_options(state);
  o.kernels = kernels;
  o.sync_updates = true;
  o.batch_turns = 4;
  return o;
}

}  // namespace

TEST_CASE("shared base: managers decide and learn as with their own copy; one's updates never reach another") {
  // With BLAS kernels the managers share the dense weights; with oneDNN's, its packed copies.
  std::string kernels;
  SUBCASE("blas") { kernels = "blas"; }
  SUBCASE("onednn") { kernels = "onednn"; }
  CAPTURE(kernels);
  TempDir tmp;
  const auto base = SharedBase::load(options_for(tmp / "unused", kernels));
  CHECK(base->policy_dir() == (grpo::test::test_model_dir() / "policy").string());
  CHECK(base->bytes() > base->packed_bytes());
  CHECK((base->packed_bytes() > 0) == (kernels == "onednn"));
  auto shared = [&](const char* state) {
    auto o = options_for(tmp / state, kernels);
    o.shared_base = base;
    return o;
  };
  EmotionManager a(shared("a")), b(shared("b")), own(options_for(tmp / "own", kernels));
  CHECK(a.open_report().fingerprint == own.open_report().fingerprint);
  const auto before = probe(own);
  CHECK(max_diff(probe(a), before) <= 1e-5);
  CHECK(max_diff(probe(b), before) <= 1e-5);

  // a and own get the same turns and answers: two updates each.
  answer_turns(a, 8);
  answer_turns(own, 8);
  REQUIRE(a.stats().updates == 2);
  REQUIRE(own.stats().updates == 2);
  const auto learned = probe(own);
  CHECK(max_diff(learned, before) > 1e-4);  // the updates moved the policy
  CHECK(max_diff(probe(a), learned) <= 1e-5);
  // b shares a's base and saw none of it.
  CHECK(max_diff(probe(b), before) <= 1e-5);
  EmotionManager late(shared("late"));  // a manager opened after a's updates starts from the base as it was
  CHECK(max_diff(probe(late), before) <= 1e-5);
}

TEST_CASE("shared base: a manager with another setting than its base's is refused, naming it") {
  TempDir tmp;
  const auto base = SharedBase::load(options_for(tmp / "unused"));
  auto o = options_for(tmp / "a");
  o.shared_base = base;
  o.embeddings = "float32";
  CHECK_THROWS_WITH_AS(EmotionManager{o},
                       "OnlineOptions::shared_base was loaded with embeddings float16, not float32 (give each setting its own SharedBase)",
                       std::invalid_argument);
  o.embeddings = "float16";
  o.policy_dir = (tmp / "elsewhere").string();
  CHECK_THROWS_AS(EmotionManager{o}, std::invalid_argument);
}
