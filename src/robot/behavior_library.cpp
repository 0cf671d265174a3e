#include "grpo/robot/behavior_library.hpp"

#include "grpo/data/labels.hpp"

#include "detail/text_util.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <set>
#include <stdexcept>

namespace grpo::robot {
namespace {

bool is_movement(ActionKind k) {
  return k == ActionKind::kTurn || k == ActionKind::kDrive || k == ActionKind::kHead || k == ActionKind::kLift;
}

// The parts a synthesised behaviour is made of, gathered from every behaviour of one emotion;
// `source` says which library behaviour each came from.
struct Segments {
  std::vector<std::pair<std::size_t, Action>> faces, says;
  std::vector<std::pair<std::size_t, std::vector<Action>>> runs;
};

Segments segments_of(const std::vector<Behavior>& behaviors) {
  Segments s;
  for (std::size_t i = 0; i < behaviors.size(); ++i) {
    std::vector<Action> run;
    for (const auto& a : behaviors[i].actions) {
      if (is_movement(a.kind)) {
        run.push_back(a);
        continue;
      }
      if (!run.empty()) s.runs.emplace_back(i, std::move(run)), run.clear();
      if (a.kind == ActionKind::kFace) s.faces.emplace_back(i, a);
      if (a.kind == ActionKind::kSay) s.says.emplace_back(i, a);
    }
    if (!run.empty()) s.runs.emplace_back(i, std::move(run));
  }
  return s;
}

std::set<std::string> tokens_of(const Behavior& b) {
  std::set<std::string> out;
  for (const auto& a : b.actions) out.insert(to_string(a));
  return out;
}

}  // namespace

BehaviorLibrary::BehaviorLibrary(std::vector<std::vector<Behavior>> per_emotion) : per_emotion_(std::move(per_emotion)) {
  for (std::size_t k = 0; k < per_emotion_.size(); ++k)
    if (per_emotion_[k].empty())
      throw std::invalid_argument("behaviour library: emotion " + std::to_string(k) + " has no behaviour");
}

BehaviorLibrary BehaviorLibrary::load(const std::string& path, const data::LabelSet& labels) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the behaviour library");
  std::vector<std::vector<Behavior>> per(labels.size());
  std::size_t line_no = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_no;
    const auto where = path + ":" + std::to_string(line_no) + ": ";
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::exception&) {
      throw std::runtime_error(where + "not a JSON object");
    }
    if (!j.is_object() || !j.contains("emotion") || !j.contains("behavior") || !j["emotion"].is_string() ||
        !j["behavior"].is_string())
      throw std::runtime_error(where + "expected {\"emotion\": LABEL, \"behavior\": TEXT}");
    for (const auto& item : j.items())
      if (item.key() != "emotion" && item.key() != "behavior")
        throw std::runtime_error(where + "unknown key '" + grpo::detail::printable(item.key()) + "'");
    const auto k = labels.find(j["emotion"].get<std::string>());
    if (!k) throw std::runtime_error(where + "unknown emotion '" + grpo::detail::printable(j["emotion"].get<std::string>()) + "'");
    try {
      per[static_cast<std::size_t>(*k)].push_back(parse_behavior(j["behavior"].get<std::string>()));
    } catch (const BehaviorError& e) {
      throw std::runtime_error(where + e.what());
    }
  }
  for (std::size_t k = 0; k < per.size(); ++k)
    if (per[k].empty()) throw std::runtime_error(path + ": no behaviour for emotion '" + labels.name(k) + "'");
  return BehaviorLibrary(std::move(per));
}

const std::vector<Behavior>& BehaviorLibrary::behaviors(std::size_t emotion) const {
  if (emotion >= per_emotion_.size())
    throw std::out_of_range("behaviour library: no emotion " + std::to_string(emotion) + " (it has " +
                            std::to_string(per_emotion_.size()) + ")");
  return per_emotion_[emotion];
}

double action_overlap(const Behavior& a, const Behavior& b) {
  const auto ta = tokens_of(a), tb = tokens_of(b);
  if (ta.empty() && tb.empty()) return 1.0;
  std::size_t common = 0;
  for (const auto& t : ta) common += tb.count(t);
  return static_cast<double>(common) / static_cast<double>(ta.size() + tb.size() - common);
}

BehaviorSynthesizer::BehaviorSynthesizer(const BehaviorLibrary& library, SynthesisOptions options)
    : library_(library), options_(std::move(options)), rng_(options_.seed_), recent_(library.num_emotions()) {
  if (options_.attempts_ < 1) throw std::invalid_argument("behaviour synthesis: attempts must be at least 1");
  if (!(options_.max_overlap_ >= 0 && options_.max_overlap_ <= 1))
    throw std::invalid_argument("behaviour synthesis: max_overlap must be in [0, 1]");
}

Behavior BehaviorSynthesizer::candidate(std::size_t emotion) {
  const auto segments = segments_of(library_.behaviors(emotion));
  auto pick = [&](std::size_t n) { return std::uniform_int_distribution<std::size_t>(0, n - 1)(rng_); };
  Behavior b;
  std::vector<Action> face, say, move1, move2;
  std::size_t say_source = static_cast<std::size_t>(-1);
  if (!segments.says.empty()) {
    const auto& s = segments.says[pick(segments.says.size())];
    say = {s.second};
    say_source = s.first;
  }
  if (!segments.faces.empty()) face = {segments.faces[pick(segments.faces.size())].second};
  if (!segments.runs.empty()) {
    // Movement runs from behaviours other than the utterance's where there are any.
    std::vector<std::size_t> others;
    for (std::size_t i = 0; i < segments.runs.size(); ++i)
      if (segments.runs[i].first != say_source) others.push_back(i);
    const std::size_t pool_size = others.empty() ? segments.runs.size() : others.size();
    const auto first = others.empty() ? pick(pool_size) : others[pick(pool_size)];
    move1 = segments.runs[first].second;
    if (segments.runs.size() > 1 && std::bernoulli_distribution(0.5)(rng_)) {
      auto second = pick(segments.runs.size());
      if (second == first) second = (second + 1) % segments.runs.size();
      move2 = segments.runs[second].second;
    }
  }
  static const char* const kOrders[] = {"fsm", "sfm", "fms", "msf", "fmsn", "sfmn", "mfsn"};
  const std::string order = kOrders[pick(sizeof kOrders / sizeof kOrders[0])];
  for (char c : order) {
    const auto& part = c == 'f' ? face : c == 's' ? say : c == 'm' ? move1 : move2;
    b.actions.insert(b.actions.end(), part.begin(), part.end());
  }
  if (order.find('n') == std::string::npos) b.actions.insert(b.actions.end(), move2.begin(), move2.end());
  if (b.actions.empty()) b = library_.behaviors(emotion)[pick(library_.behaviors(emotion).size())];
  clamp_behavior(b, options_.limits_);
  return b;
}

Behavior BehaviorSynthesizer::next(std::size_t emotion) {
  library_.behaviors(emotion);  // throws for an unknown emotion
  auto& recent = recent_[emotion];
  Behavior best;
  double best_overlap = 2;
  for (int attempt = 0; attempt < options_.attempts_; ++attempt) {
    auto b = candidate(emotion);
    double overlap = 0;
    for (const auto& r : recent) overlap = std::max(overlap, action_overlap(b, r));
    if (overlap < best_overlap) {
      best = std::move(b);
      best_overlap = overlap;
    }
    if (best_overlap <= options_.max_overlap_) break;
  }
  last_overlap_ = best_overlap;
  recent.push_back(best);
  while (recent.size() > options_.history_) recent.pop_front();
  return best;
}

}  // namespace grpo::robot
