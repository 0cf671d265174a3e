#include "grpo/data/naive_bayes.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace grpo::data {
namespace {

bool is_word_byte(unsigned char c) { return std::isalnum(c) || c == '\'' || c >= 0x80; }

}  // namespace

std::vector<std::string> bag_of_words_tokens(std::string_view text) {
  std::vector<std::string> out;
  std::size_t i = 0;
  while (i < text.size()) {
    while (i < text.size() && !is_word_byte(static_cast<unsigned char>(text[i]))) ++i;
    std::size_t j = i;
    while (j < text.size() && is_word_byte(static_cast<unsigned char>(text[j]))) ++j;
    std::size_t a = i, b = j;
    while (a < b && text[a] == '\'') ++a;
    while (b > a && text[b - 1] == '\'') --b;
    if (a < b) {
      std::string w(text.substr(a, b - a));
      for (auto& c : w) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      out.push_back(std::move(w));
    }
    i = j;
  }
  return out;
}

NaiveBayes::NaiveBayes(NaiveBayesOptions options) : options_(options) {
  if (!(options_.alpha > 0.0))
    throw std::invalid_argument("naive Bayes: alpha must be positive, got " + std::to_string(options_.alpha));
}

void NaiveBayes::fit(const std::vector<DialogueRecord>& records, std::size_t num_classes) {
  std::vector<std::string> texts;
  std::vector<int> classes;
  texts.reserve(records.size());
  classes.reserve(records.size());
  for (const auto& r : records) {
    texts.push_back(format_text(r));
    classes.push_back(r.emotion);
  }
  fit(texts, classes, num_classes);
}

void NaiveBayes::fit(const std::vector<std::string>& texts, const std::vector<int>& classes, std::size_t num_classes) {
  if (texts.size() != classes.size())
    throw std::invalid_argument("naive Bayes: " + std::to_string(texts.size()) + " texts but " +
                                std::to_string(classes.size()) + " classes");
  if (texts.empty()) throw std::invalid_argument("naive Bayes: no training examples");
  int max_class = -1;
  for (std::size_t i = 0; i < classes.size(); ++i) {
    if (classes[i] < 0)
      throw std::invalid_argument("naive Bayes: example " + std::to_string(i) + " has class " + std::to_string(classes[i]));
    max_class = std::max(max_class, classes[i]);
  }
  const std::size_t k_classes = num_classes ? num_classes : static_cast<std::size_t>(max_class) + 1;
  if (static_cast<std::size_t>(max_class) >= k_classes)
    throw std::invalid_argument("naive Bayes: class " + std::to_string(max_class) + " out of range for " +
                                std::to_string(k_classes) + " classes");

  std::unordered_map<std::string, std::size_t> vocab;
  std::vector<double> counts;  // [V, K]
  std::vector<double> docs(k_classes, 0.0), totals(k_classes, 0.0);
  for (std::size_t i = 0; i < texts.size(); ++i) {
    const auto k = static_cast<std::size_t>(classes[i]);
    docs[k] += 1.0;
    for (auto& w : bag_of_words_tokens(texts[i])) {
      auto [it, inserted] = vocab.emplace(std::move(w), vocab.size());
      if (inserted) counts.resize(vocab.size() * k_classes, 0.0);
      counts[it->second * k_classes + k] += 1.0;
      totals[k] += 1.0;
    }
  }
  const double v = static_cast<double>(vocab.size());
  const double n = static_cast<double>(texts.size());
  log_prior_.assign(k_classes, 0.0);
  for (std::size_t k = 0; k < k_classes; ++k)
    log_prior_[k] = docs[k] > 0 ? std::log(docs[k] / n) : -std::numeric_limits<double>::infinity();
  log_likelihood_.assign(counts.size(), 0.0);
  for (std::size_t w = 0; w < vocab.size(); ++w)
    for (std::size_t k = 0; k < k_classes; ++k)
      log_likelihood_[w * k_classes + k] =
          std::log((counts[w * k_classes + k] + options_.alpha) / (totals[k] + options_.alpha * v));
  vocab_ = std::move(vocab);
}

std::vector<double> NaiveBayes::predict_log_proba(std::string_view text) const {
  if (!fitted()) throw std::logic_error("naive Bayes: predict before fit");
  const std::size_t k_classes = log_prior_.size();
  std::vector<double> score = log_prior_;
  for (const auto& w : bag_of_words_tokens(text)) {
    auto it = vocab_.find(w);
    if (it == vocab_.end()) continue;
    const double* row = &log_likelihood_[it->second * k_classes];
    for (std::size_t k = 0; k < k_classes; ++k) score[k] += row[k];
  }
  const double top = *std::max_element(score.begin(), score.end());
  double sum = 0.0;
  for (double s : score) sum += std::exp(s - top);
  const double log_z = top + std::log(sum);
  for (double& s : score) s -= log_z;
  return score;
}

std::vector<double> NaiveBayes::predict_proba(std::string_view text) const {
  auto p = predict_log_proba(text);
  for (double& x : p) x = std::exp(x);
  return p;
}

int NaiveBayes::predict(std::string_view text) const {
  const auto s = predict_log_proba(text);
  return static_cast<int>(std::max_element(s.begin(), s.end()) - s.begin());
}

std::vector<int> NaiveBayes::predict(const std::vector<DialogueRecord>& records) const {
  std::vector<int> out;
  out.reserve(records.size());
  for (const auto& r : records) out.push_back(predict(format_text(r)));
  return out;
}

}  // namespace grpo::data
