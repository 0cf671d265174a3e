#pragma once
/// \file
/// Classification metrics for an emotion classifier: accuracy, macro-F1, per-class precision,
/// recall, F1 and support, and the confusion matrix, as a text table and as JSON.
///
/// Conventions follow scikit-learn's classification_report with zero_division=0: a class with no
/// predictions has precision 0, a class with no examples has recall 0, and F1 is 0 when precision
/// + recall is 0. Macro averages are taken over the classes that occur in the truth or in the
/// predictions (scikit-learn's default when labels= is not given), so a label set with a class
/// that a test split never uses is not penalised for it.
///
/// to_json() layout:
///
///     {"accuracy": 0.9, "macro_f1": 0.89, "macro_precision": ..., "macro_recall": ...,
///      "weighted_f1": ..., "total": 900, "correct": 810, "labels": ["anger_frustration", ...],
///      "per_class": [{"name": "anger_frustration", "display": "Anger/Frustration", "precision": ...,
///                     "recall": ..., "f1": ..., "support": 150, "predicted": 148}, ...],
///      "confusion": [[...], ...]}   // confusion[truth][predicted]

#include "grpo/data/labels.hpp"

#include <cstddef>
#include <string>
#include <vector>

namespace grpo::data {

/// Metrics of one class.
///
/// Example:
///
///     for (const auto& m : report.per_class) std::cout << m.display << " F1 " << m.f1 << "\n";
struct ClassMetrics {
  std::string name;           ///< machine name
  std::string display;        ///< display name
  double precision = 0.0;     ///< correct / predicted as this class (0 when none predicted)
  double recall = 0.0;        ///< correct / support (0 when no support)
  double f1 = 0.0;            ///< harmonic mean of precision and recall (0 when both are 0)
  std::size_t support = 0;    ///< examples whose truth is this class
  std::size_t predicted = 0;  ///< examples predicted as this class
};

/// Metrics over a labelled set.
///
/// Example:
///
///     const auto report = grpo::data::compute_report({0, 1, 1, 2}, {0, 1, 2, 2},
///                                                   grpo::data::LabelSet::paper_default());
///     report.accuracy;       // 0.75
///     report.confusion[1];   // {0, 1, 1, 0, 0, 0}
///     std::cout << report.to_table();
struct ClassificationReport {
  double accuracy = 0.0;
  double macro_f1 = 0.0;
  double macro_precision = 0.0;
  double macro_recall = 0.0;
  double weighted_f1 = 0.0;  ///< F1 averaged with support as weights
  std::size_t total = 0;
  std::size_t correct = 0;
  std::vector<ClassMetrics> per_class;                ///< one per label, in index order
  std::vector<std::vector<std::size_t>> confusion;    ///< [truth][predicted], K x K

  /// A readable table: per-class precision, recall, F1, support; the averages; the confusion
  /// matrix with rows = truth.
  std::string to_table() const;
  /// The JSON text described in the file comment.
  std::string to_json() const;
};

/// Computes the report; throws std::invalid_argument when the sizes differ, the set is empty or
/// a class index is outside the label set.
ClassificationReport compute_report(const std::vector<int>& truth, const std::vector<int>& predicted,
                                    const LabelSet& labels);

}  // namespace grpo::data
