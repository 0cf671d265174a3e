#include "grpo/rl/rewards.hpp"

#include "io/file_util.hpp"

#include <ATen/ATen.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <stdexcept>

namespace grpo::rl {
namespace {

using nlohmann::json;

void add_pair(SimilarityRewardConfig& c, std::size_t a, std::size_t b) {
  c.similar[a][b] = c.similar[b][a] = true;
}

}  // namespace

SimilarityRewardConfig SimilarityRewardConfig::none(std::size_t num_classes) {
  SimilarityRewardConfig c;
  c.similar.assign(num_classes, std::vector<bool>(num_classes, false));
  return c;
}

SimilarityRewardConfig SimilarityRewardConfig::paper_default() {
  // 0 anger_frustration, 1 confusion_sorrow_boredom, 2 disgust_surprise_alarm_fear,
  // 3 interest_desire, 4 joy_hope, 5 understanding_gratitude_relief
  auto c = none(6);
  add_pair(c, 3, 4);  // the paper's example
  add_pair(c, 4, 5);  // positive valence: hope and relief/gratitude
  add_pair(c, 0, 2);  // negative, high arousal (the paper's model confused them)
  add_pair(c, 0, 1);  // frustration and confusion
  return c;
}

SimilarityRewardConfig SimilarityRewardConfig::paper_default(const data::LabelSet& labels) {
  static const char* const kPairs[][2] = {{"interest_desire", "joy_hope"},
                                          {"joy_hope", "understanding_gratitude_relief"},
                                          {"anger_frustration", "disgust_surprise_alarm_fear"},
                                          {"anger_frustration", "confusion_sorrow_boredom"}};
  auto c = none(labels.size());
  for (const auto& pair : kPairs) {
    const auto a = labels.find(pair[0]), b = labels.find(pair[1]);
    if (!a || !b) return none(labels.size());
    add_pair(c, static_cast<std::size_t>(*a), static_cast<std::size_t>(*b));
  }
  return c;
}

SimilarityRewardConfig SimilarityRewardConfig::parse(const std::string& json_text, const data::LabelSet& labels,
                                                     const std::string& source) {
  const json j = json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) throw std::runtime_error(source + ": not a valid JSON object");
  auto c = none(labels.size());
  try {
    for (const auto& [key, _] : j.items())
      if (key != "version" && key != "yes" && key != "no" && key != "similar")
        throw std::runtime_error("unknown key '" + key + "' (version, yes, no, similar)");
    for (const char* answer : {"yes", "no"})
      if (j.contains(answer)) {
        if (!j[answer].is_object()) throw std::runtime_error(std::string("'") + answer + "' must be an object {same, similar, other}");
        for (const auto& [key, v] : j[answer].items()) {
          if (key != "same" && key != "similar" && key != "other")
            throw std::runtime_error("unknown key '" + key + "' in '" + answer + "' (same, similar, other)");
          if (!v.is_number()) throw std::runtime_error(std::string("'") + answer + "." + key + "' must be a number");
        }
      }
    if (j.value("version", 1) != 1) throw std::runtime_error("unsupported version " + j["version"].dump());
    if (j.contains("yes")) {
      c.yes_same = j["yes"].value("same", c.yes_same);
      c.yes_similar = j["yes"].value("similar", c.yes_similar);
      c.yes_other = j["yes"].value("other", c.yes_other);
    }
    if (j.contains("no")) {
      c.no_same = j["no"].value("same", c.no_same);
      c.no_similar = j["no"].value("similar", c.no_similar);
      c.no_other = j["no"].value("other", c.no_other);
    }
    if (j.contains("similar")) {
      for (const auto& pair : j["similar"]) {
        if (!pair.is_array() || pair.size() != 2) throw std::runtime_error("each 'similar' entry must be a pair of labels");
        const auto a = static_cast<std::size_t>(labels.index_of(pair[0].get<std::string>()));
        const auto b = static_cast<std::size_t>(labels.index_of(pair[1].get<std::string>()));
        if (a == b) throw std::runtime_error("a class cannot be similar to itself: " + pair.dump());
        add_pair(c, a, b);
      }
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(source + ": " + e.what());
  }
  return c;
}

SimilarityRewardConfig SimilarityRewardConfig::load(const std::string& path, const data::LabelSet& labels) {
  return parse(io::read_text_file(path), labels, path);
}

std::string SimilarityRewardConfig::to_json(const data::LabelSet& labels) const {
  json pairs = json::array();
  for (std::size_t a = 0; a < similar.size(); ++a)
    for (std::size_t b = a + 1; b < similar.size(); ++b)
      if (similar[a][b]) pairs.push_back({labels.name(a), labels.name(b)});
  return json{{"version", 1},
              {"yes", {{"same", yes_same}, {"similar", yes_similar}, {"other", yes_other}}},
              {"no", {{"same", no_same}, {"similar", no_similar}, {"other", no_other}}},
              {"similar", pairs}}
      .dump(2);
}

at::Tensor SimilarityRewardConfig::similarity_matrix() const {
  const auto K = static_cast<std::int64_t>(similar.size());
  auto m = at::zeros({K, K}, at::kFloat);
  for (std::int64_t a = 0; a < K; ++a)
    for (std::int64_t b = 0; b < K; ++b)
      if (similar[static_cast<std::size_t>(a)][static_cast<std::size_t>(b)]) m[a][b] = 1.0f;
  return m;
}

at::Tensor similarity_rewards_all(const at::Tensor& shown_class, const at::Tensor& approved,
                                  const SimilarityRewardConfig& config) {
  const auto K = static_cast<std::int64_t>(config.num_classes());
  const auto B = shown_class.size(0);
  const auto dev = shown_class.device();
  auto classes = at::arange(K, at::TensorOptions().dtype(at::kLong).device(dev)).unsqueeze(0).expand({B, K});
  auto same = classes.eq(shown_class.unsqueeze(1));                                     // [B, K]
  auto sim = config.similarity_matrix().to(dev).index_select(0, shown_class).gt(0.5);  // [B, K]
  auto yes = approved.to(at::kBool).unsqueeze(1);
  auto value = [&](double s, double m, double o) {
    return at::where(same, at::full({}, s), at::where(sim, at::full({}, m), at::full({}, o)));
  };
  return at::where(yes, value(config.yes_same, config.yes_similar, config.yes_other),
                   value(config.no_same, config.no_similar, config.no_other))
      .to(at::kFloat);
}

at::Tensor similarity_rewards(const at::Tensor& candidates, const at::Tensor& shown_class, const at::Tensor& approved,
                              const SimilarityRewardConfig& config) {
  return similarity_rewards_all(shown_class, approved, config).gather(1, candidates);
}

at::Tensor proxy_rewards_all(const at::Tensor& labels, const at::Tensor& probs, const SimilarityRewardConfig& similar,
                             const ProxyRewardOptions& o) {
  const auto B = probs.size(0), K = probs.size(1);
  const auto p = probs.detach().to(at::kFloat);
  auto classes = at::arange(K, at::TensorOptions().dtype(at::kLong).device(p.device())).unsqueeze(0).expand({B, K});
  auto agree = classes.eq(labels.unsqueeze(1)).to(at::kFloat);  // [B, K]

  // margin(c) = p(c) - max over the other classes: the top two probabilities are all it needs.
  auto top2 = std::get<0>(p.topk(2, 1));                       // [B, 2]
  auto best = top2.select(1, 0).unsqueeze(1), second = top2.select(1, 1).unsqueeze(1);
  auto max_other = at::where(p.ge(best), second.expand({B, K}), best.expand({B, K}));
  auto margin = p - max_other;

  auto sim = similar.similarity_matrix().to(p.device()).index_select(0, labels);  // [B, K]
  auto consistent = at::clamp_max(agree + sim, 1.0);
  auto entropy = -(p * at::log(p.clamp_min(1e-12))) / std::log(static_cast<double>(K));
  return o.agreement_weight * agree + o.margin_weight * margin + o.consistency_weight * consistent +
         o.entropy_weight * entropy;
}

at::Tensor proxy_rewards(const at::Tensor& candidates, const at::Tensor& labels, const at::Tensor& probs,
                         const SimilarityRewardConfig& similar, const ProxyRewardOptions& options) {
  return proxy_rewards_all(labels, probs, similar, options).gather(1, candidates);
}

}  // namespace grpo::rl
