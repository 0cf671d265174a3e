#include "grpo/io/token_batch_json.hpp"

#include "io/file_util.hpp"

#include <nlohmann/json.hpp>
#include <stdexcept>

namespace grpo::io {
namespace {

using nlohmann::json;

// A [B, L] integer matrix; rows must all have the same length.
std::vector<std::int64_t> read_matrix(const json& j, const char* key, const std::string& source, std::int64_t& rows,
                                      std::int64_t& cols) {
  if (!j.is_array()) throw std::runtime_error(source + ": '" + key + "' must be a list of lists of integers");
  rows = static_cast<std::int64_t>(j.size());
  cols = -1;
  std::vector<std::int64_t> out;
  for (std::size_t r = 0; r < j.size(); ++r) {
    const auto& row = j[r];
    if (!row.is_array()) throw std::runtime_error(source + ": '" + key + "' row " + std::to_string(r) + " is not a list");
    if (cols < 0) cols = static_cast<std::int64_t>(row.size());
    if (static_cast<std::int64_t>(row.size()) != cols)
      throw std::runtime_error(source + ": '" + key + "' row " + std::to_string(r) + " has " +
                               std::to_string(row.size()) + " values, row 0 has " + std::to_string(cols));
    for (std::size_t c = 0; c < row.size(); ++c) {
      if (!row[c].is_number_integer())
        throw std::runtime_error(source + ": '" + key + "' [" + std::to_string(r) + "][" + std::to_string(c) +
                                 "] is not an integer: " + row[c].dump());
      out.push_back(row[c].get<std::int64_t>());
    }
  }
  if (cols < 0) cols = 0;
  return out;
}

}  // namespace

text::TokenBatch parse_token_batch_json(const std::string& json_text, const std::string& source) {
  json j = json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw std::runtime_error(source + ": not valid JSON");
  if (!j.is_object() || !j.contains("input_ids"))
    throw std::runtime_error(source + ": expected an object with \"input_ids\" (and optionally \"attention_mask\")");
  text::TokenBatch batch;
  batch.input_ids = read_matrix(j["input_ids"], "input_ids", source, batch.batch, batch.length);
  if (batch.batch == 0 || batch.length == 0) throw std::runtime_error(source + ": 'input_ids' is empty");
  if (j.contains("attention_mask")) {
    std::int64_t rows = 0, cols = 0;
    batch.attention_mask = read_matrix(j["attention_mask"], "attention_mask", source, rows, cols);
    if (rows != batch.batch || cols != batch.length)
      throw std::runtime_error(source + ": 'attention_mask' is [" + std::to_string(rows) + ", " + std::to_string(cols) +
                               "] but 'input_ids' is [" + std::to_string(batch.batch) + ", " +
                               std::to_string(batch.length) + "]");
  } else {
    batch.attention_mask.assign(batch.input_ids.size(), 1);
  }
  try {
    batch.validate();
  } catch (const std::exception& e) {
    throw std::runtime_error(source + ": " + e.what());
  }
  return batch;
}

text::TokenBatch read_token_batch_json(const std::string& path) {
  return parse_token_batch_json(read_text_file(path), path);
}

}  // namespace grpo::io
