#pragma once
// An option whose value is one of an enum's names (grpo/rl/choices.hpp, grpo/runtime.hpp): the
// field keeps the enum, the command line and --help its names, the default shown is the field's.

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace grpo {

/// `parse` maps a name to E (it sees only names in `names`), `name` E to its name.
template <class E, class Parse, class Name>
CLI::Option* add_choice_option(CLI::App* cmd, const std::string& flag, E& field, const std::vector<std::string>& names,
                               Parse parse, Name name, const std::string& help) {
  return cmd->add_option_function<std::string>(flag, [&field, parse](const std::string& s) { field = parse(s); }, help)
      ->check(CLI::IsMember(names))
      ->default_str(name(field));
}

}  // namespace grpo
