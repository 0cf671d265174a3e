#pragma once
// Private: an enum's names written once, as a table of (name, value) in the order help texts and
// error messages list them; parsing, naming and the list of names all read the table.
//
//     const EnumNames<Precision> kPrecisions = {{"float32", Precision::kFloat32}, {"bfloat16", Precision::kBFloat16}};
//     value_named(kPrecisions, "bfloat16");   // Precision::kBFloat16 (std::nullopt for another name)
//     name_of(kPrecisions, Precision::kFloat32);   // "float32"
//     listing(kPrecisions);                   // "float32 or bfloat16"

#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace grpo::detail {

template <class E>
using EnumNames = std::vector<std::pair<std::string, E>>;

template <class E>
std::optional<E> value_named(const EnumNames<E>& table, const std::string& name) {
  for (const auto& [n, value] : table)
    if (n == name) return value;
  return std::nullopt;
}

/// Throws std::logic_error for a value the table lacks (a table that misses an enumerator).
template <class E>
std::string name_of(const EnumNames<E>& table, E value) {
  for (const auto& [name, v] : table)
    if (v == value) return name;
  throw std::logic_error("an enum value without a name");
}

template <class E>
std::vector<std::string> names_of(const EnumNames<E>& table) {
  std::vector<std::string> out;
  for (const auto& entry : table) out.push_back(entry.first);
  return out;
}

/// The names as a sentence lists them: "a, b or c".
template <class E>
std::string listing(const EnumNames<E>& table) {
  std::string out;
  for (std::size_t i = 0; i < table.size(); ++i)
    out += (i == 0 ? "" : i + 1 == table.size() ? " or " : ", ") + table[i].first;
  return out;
}

/// The value named `name`, or std::invalid_argument "unknown WHAT 'NAME' (HOW a, b or c)" (HOW:
/// "expected", "use", or "" for the names alone).
template <class E>
E parse_named(const EnumNames<E>& table, const std::string& name, const std::string& what, const std::string& how) {
  if (const auto value = value_named(table, name)) return *value;
  throw std::invalid_argument("unknown " + what + " '" + name + "' (" + (how.empty() ? "" : how + " ") + listing(table) + ")");
}

}  // namespace grpo::detail
