#pragma once
// Private file helpers shared by the writers.

#include <string>
#include <string_view>

namespace grpo::io {

/// Reads a whole file; throws std::runtime_error("cannot read PATH: reason").
std::string read_text_file(const std::string& path);

/// Writes `bytes` to `path` through a temporary file in the same directory that is flushed to disk
/// and renamed over `path`: readers see the old file or the new one, never a partial one.
void write_file_atomic(const std::string& path, std::string_view bytes);

}  // namespace grpo::io
