#include "grpo/data/metrics.hpp"

#include <algorithm>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace grpo::data {

ClassificationReport compute_report(const std::vector<int>& truth, const std::vector<int>& predicted,
                                    const LabelSet& labels) {
  if (truth.size() != predicted.size())
    throw std::invalid_argument("compute_report: " + std::to_string(truth.size()) + " true labels but " +
                                std::to_string(predicted.size()) + " predictions");
  if (truth.empty()) throw std::invalid_argument("compute_report: no examples");
  const std::size_t k = labels.size();
  if (k == 0) throw std::invalid_argument("compute_report: empty label set");
  auto check = [&](int c, const char* what, std::size_t i) {
    if (c < 0 || static_cast<std::size_t>(c) >= k)
      throw std::invalid_argument(std::string("compute_report: ") + what + " class " + std::to_string(c) +
                                  " at position " + std::to_string(i) + " is outside the " + std::to_string(k) +
                                  " labels");
  };

  ClassificationReport r;
  r.total = truth.size();
  r.confusion.assign(k, std::vector<std::size_t>(k, 0));
  for (std::size_t i = 0; i < truth.size(); ++i) {
    check(truth[i], "true", i);
    check(predicted[i], "predicted", i);
    r.confusion[static_cast<std::size_t>(truth[i])][static_cast<std::size_t>(predicted[i])]++;
    r.correct += truth[i] == predicted[i];
  }
  r.accuracy = static_cast<double>(r.correct) / static_cast<double>(r.total);

  std::size_t present = 0;
  for (std::size_t c = 0; c < k; ++c) {
    ClassMetrics m;
    m.name = labels.name(c);
    m.display = labels.display(c);
    const std::size_t tp = r.confusion[c][c];
    for (std::size_t o = 0; o < k; ++o) {
      m.support += r.confusion[c][o];
      m.predicted += r.confusion[o][c];
    }
    m.precision = m.predicted ? static_cast<double>(tp) / static_cast<double>(m.predicted) : 0.0;
    m.recall = m.support ? static_cast<double>(tp) / static_cast<double>(m.support) : 0.0;
    m.f1 = m.precision + m.recall > 0 ? 2 * m.precision * m.recall / (m.precision + m.recall) : 0.0;
    if (m.support || m.predicted) {
      ++present;
      r.macro_precision += m.precision;
      r.macro_recall += m.recall;
      r.macro_f1 += m.f1;
    }
    r.weighted_f1 += m.f1 * static_cast<double>(m.support);
    r.per_class.push_back(std::move(m));
  }
  r.macro_precision /= static_cast<double>(present);
  r.macro_recall /= static_cast<double>(present);
  r.macro_f1 /= static_cast<double>(present);
  r.weighted_f1 /= static_cast<double>(r.total);
  return r;
}

std::string ClassificationReport::to_table() const {
  std::size_t width = 12;
  for (const auto& m : per_class) width = std::max(width, m.display.size());
  const int w = static_cast<int>(width);
  std::ostringstream o;
  o << std::fixed << std::setprecision(3);
  o << std::left << std::setw(w) << "class" << std::right << std::setw(11) << "precision" << std::setw(8) << "recall"
    << std::setw(8) << "f1" << std::setw(9) << "support" << "\n";
  for (const auto& m : per_class)
    o << std::left << std::setw(w) << m.display << std::right << std::setw(11) << m.precision << std::setw(8)
      << m.recall << std::setw(8) << m.f1 << std::setw(9) << m.support << "\n";
  o << "\n";
  o << std::left << std::setw(w) << "accuracy" << std::right << std::setw(11) << "" << std::setw(8) << ""
    << std::setw(8) << accuracy << std::setw(9) << total << "\n";
  o << std::left << std::setw(w) << "macro avg" << std::right << std::setw(11) << macro_precision << std::setw(8)
    << macro_recall << std::setw(8) << macro_f1 << std::setw(9) << total << "\n";
  o << std::left << std::setw(w) << "weighted f1" << std::right << std::setw(11) << "" << std::setw(8) << ""
    << std::setw(8) << weighted_f1 << std::setw(9) << total << "\n";

  o << "\nconfusion matrix (rows: truth, columns: predicted)\n";
  std::vector<std::string> row_names;
  std::size_t name_width = 0, cell = 6;
  for (std::size_t t = 0; t < per_class.size(); ++t) {
    row_names.push_back(std::to_string(t) + " " + per_class[t].display);
    name_width = std::max(name_width, row_names.back().size());
  }
  for (const auto& row : confusion)
    for (auto v : row) cell = std::max(cell, std::to_string(v).size() + 2);
  o << std::left << std::setw(static_cast<int>(name_width)) << "" << std::right;
  for (std::size_t c = 0; c < per_class.size(); ++c) o << std::setw(static_cast<int>(cell)) << c;
  o << "\n";
  for (std::size_t t = 0; t < confusion.size(); ++t) {
    o << std::left << std::setw(static_cast<int>(name_width)) << row_names[t] << std::right;
    for (auto v : confusion[t]) o << std::setw(static_cast<int>(cell)) << v;
    o << "\n";
  }
  return o.str();
}

std::string ClassificationReport::to_json() const {
  nlohmann::ordered_json j;
  j["accuracy"] = accuracy;
  j["macro_f1"] = macro_f1;
  j["macro_precision"] = macro_precision;
  j["macro_recall"] = macro_recall;
  j["weighted_f1"] = weighted_f1;
  j["total"] = total;
  j["correct"] = correct;
  j["labels"] = nlohmann::ordered_json::array();
  for (const auto& m : per_class) j["labels"].push_back(m.name);
  j["per_class"] = nlohmann::ordered_json::array();
  for (const auto& m : per_class)
    j["per_class"].push_back({{"name", m.name},
                              {"display", m.display},
                              {"precision", m.precision},
                              {"recall", m.recall},
                              {"f1", m.f1},
                              {"support", m.support},
                              {"predicted", m.predicted}});
  j["confusion"] = confusion;
  return j.dump(2) + "\n";
}

}  // namespace grpo::data
