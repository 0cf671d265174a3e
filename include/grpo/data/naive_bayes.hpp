#pragma once
/// \file
/// A multinomial bag-of-words naive Bayes classifier: the difficulty baseline of a dialogue set.
///
/// Features are the lowercased word tokens of format_text(record) ("HUMAN: ... ROBOT: ..."):
/// maximal runs of ASCII letters, digits, apostrophes and non-ASCII bytes, with apostrophes
/// trimmed from the ends ("Let's" -> "let's", "Eek!" -> "eek"). Punctuation and word order are
/// not seen. Training counts words per class; prediction sums, in log space,
///
///     log P(c) + sum over tokens w of log((count(w, c) + alpha) / (total(c) + alpha * V))
///
/// with P(c) the class frequency, V the training vocabulary size and alpha = 1 (Laplace), as
/// scikit-learn's MultinomialNB does on CountVectorizer features; words not seen in training
/// are ignored.

#include "grpo/data/dialogue.hpp"

#include <cstddef>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace grpo::data {

/// Naive Bayes settings.
///
/// Example:
///
///     grpo::data::NaiveBayes lidstone(grpo::data::NaiveBayesOptions{0.5});
struct NaiveBayesOptions {
  double alpha = 1.0;  ///< additive (Laplace) smoothing, > 0
};

/// The tokens naive Bayes sees: lowercased words (see the file comment).
std::vector<std::string> bag_of_words_tokens(std::string_view text);

/// Multinomial naive Bayes over bag-of-words tokens.
///
/// Example:
///
///     grpo::data::NaiveBayes nb;
///     nb.fit(train_records, labels.size());
///     int k = nb.predict("HUMAN: Should we draw a circle? ROBOT: Yay! Me happy!");
///     std::vector<double> p = nb.predict_proba(grpo::data::format_text(record));  // sums to 1
///     std::vector<int> predicted = nb.predict(test_records);
class NaiveBayes {
 public:
  explicit NaiveBayes(NaiveBayesOptions options = {});

  /// Trains on format_text() of every record, with classes 0..num_classes-1 (0: one more than
  /// the largest emotion seen). Throws std::invalid_argument for no records or an emotion out of
  /// range.
  void fit(const std::vector<DialogueRecord>& records, std::size_t num_classes = 0);
  /// Trains on texts and their class indices.
  void fit(const std::vector<std::string>& texts, const std::vector<int>& classes, std::size_t num_classes = 0);

  /// Log-probabilities of every class (normalised: log-sum-exp is 0). Throws std::logic_error
  /// before fit().
  std::vector<double> predict_log_proba(std::string_view text) const;
  /// Probabilities of every class, summing to 1.
  std::vector<double> predict_proba(std::string_view text) const;
  /// The most probable class (the lowest index on a tie).
  int predict(std::string_view text) const;
  /// predict(format_text(r)) for every record.
  std::vector<int> predict(const std::vector<DialogueRecord>& records) const;

  bool fitted() const { return !log_prior_.empty(); }
  std::size_t num_classes() const { return log_prior_.size(); }
  std::size_t vocabulary_size() const { return vocab_.size(); }

 private:
  NaiveBayesOptions options_;
  std::unordered_map<std::string, std::size_t> vocab_;  // word -> row of log_likelihood_
  std::vector<double> log_prior_;                       // [K]
  std::vector<double> log_likelihood_;                  // [V, K], row-major
};

}  // namespace grpo::data
