#pragma once
// A pair of flags, "--x" and "--no-x", for a setting whose default is decided elsewhere (a preset's):
// the field stays empty unless one of them is given. (A negatable CLI11 flag bound to a
// std::optional<bool> was seen to override the default when neither was given.)

#include <CLI/CLI.hpp>

#include <optional>
#include <string>

namespace grpo {

/// `on` sets `field` to true, `off` to false; the two exclude each other.
inline void add_switch_flags(CLI::App* cmd, const std::string& on, const std::string& off, std::optional<bool>& field,
                             const std::string& on_help, const std::string& off_help) {
  auto* yes = cmd->add_flag_callback(on, [&field] { field = true; }, on_help);
  cmd->add_flag_callback(off, [&field] { field = false; }, off_help)->excludes(yes);
}

}  // namespace grpo
