#pragma once
/// \file
/// Reads a token batch from JSON (torch-free): the `inputs.json` layout of the parity fixtures.
///
///     {"input_ids": [[1, 287, 50, 2, 0], ...],        // [B, L] integers, rows of equal length
///      "attention_mask": [[1, 1, 1, 1, 0], ...]}      // optional, [B, L] of 0/1; default all ones
///
/// Other keys (such as "lengths") are ignored.

#include "grpo/text/token_batch.hpp"

#include <string>

namespace grpo::io {

/// Parses the JSON text; `source` names it in errors (std::runtime_error).
text::TokenBatch parse_token_batch_json(const std::string& json_text, const std::string& source = "inputs");
/// Reads and parses a file.
text::TokenBatch read_token_batch_json(const std::string& path);

}  // namespace grpo::io
