#pragma once
// Private, torch-free: strict reading of one JSON object's fields, the one reader behind the log
// records (grpo/online/log_records.hpp) and the study's files (src/study/study_report.cpp). Every
// message is one line starting with `where` ("PATH:12 (turn)", "STUDY/study.json: participant 3"):
//
//     WHERE: missing "KEY"
//     WHERE: "KEY" must be an integer, got string

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace grpo::io {

class JsonFields {
 public:
  /// Throws "WHERE: must be an object, got TYPE" for anything but an object.
  JsonFields(const nlohmann::json& object, std::string where) : j_(object), where_(std::move(where)) {
    if (!j_.is_object()) fail(std::string("must be an object, got ") + j_.type_name());
  }

  [[noreturn]] void fail(const std::string& what) const { throw std::runtime_error(where_ + ": " + what); }
  const std::string& where() const { return where_; }
  bool has(const char* key) const { return j_.contains(key); }
  const nlohmann::json& need(const char* key) const {
    const auto it = j_.find(key);
    if (it == j_.end()) fail(std::string("missing \"") + key + "\"");
    return *it;
  }
  [[noreturn]] void wrong(const char* key, const char* expected, const nlohmann::json& v) const {
    fail(std::string("\"") + key + "\" must be " + expected + ", got " + v.type_name());
  }

  // Required fields.
  std::string string(const char* key) const {
    const auto& v = need(key);
    if (!v.is_string()) wrong(key, "a string", v);
    return v.get<std::string>();
  }
  bool boolean(const char* key) const {
    const auto& v = need(key);
    if (!v.is_boolean()) wrong(key, "a boolean", v);
    return v.get<bool>();
  }
  double number(const char* key) const {
    const auto& v = need(key);
    if (!v.is_number()) wrong(key, "a number", v);
    return v.get<double>();
  }
  std::int64_t integer(const char* key) const {
    const auto& v = need(key);
    if (!v.is_number_integer()) wrong(key, "an integer", v);
    return v.get<std::int64_t>();
  }
  /// An integer >= 0.
  std::size_t count(const char* key) const {
    const auto v = integer(key);
    if (v < 0) fail(std::string("\"") + key + "\" must be at least 0, got " + std::to_string(v));
    return static_cast<std::size_t>(v);
  }
  const nlohmann::json& array(const char* key) const {
    const auto& v = need(key);
    if (!v.is_array()) wrong(key, "an array", v);
    return v;
  }

  // Optional fields: absent gives the fallback; present, they must have their type.
  std::string opt_string(const char* key, std::string fallback = "") const { return has(key) ? string(key) : fallback; }
  bool opt_boolean(const char* key, bool fallback = false) const { return has(key) ? boolean(key) : fallback; }
  double opt_number(const char* key, double fallback = 0) const { return has(key) ? number(key) : fallback; }
  std::int64_t opt_integer(const char* key, std::int64_t fallback = 0) const { return has(key) ? integer(key) : fallback; }
  /// Absent: none.
  std::optional<std::int64_t> maybe_integer(const char* key) const {
    if (!has(key)) return std::nullopt;
    return integer(key);
  }
  /// Absent or null: none.
  std::optional<std::string> maybe_string(const char* key) const {
    if (!has(key) || need(key).is_null()) return std::nullopt;
    return string(key);
  }
  std::vector<std::string> opt_strings(const char* key) const { return opt_array<std::string>(key, "an array of strings", &nlohmann::json::is_string); }
  std::vector<std::int64_t> opt_integers(const char* key) const {
    return opt_array<std::int64_t>(key, "an array of integers", &nlohmann::json::is_number_integer);
  }
  std::vector<double> opt_numbers(const char* key) const { return opt_array<double>(key, "an array of numbers", &nlohmann::json::is_number); }

 private:
  template <class T>
  std::vector<T> opt_array(const char* key, const char* expected, bool (nlohmann::json::*is)() const noexcept) const {
    std::vector<T> out;
    if (!has(key)) return out;
    const auto& v = need(key);
    if (!v.is_array()) wrong(key, expected, v);
    for (const auto& e : v) {
      if (!(e.*is)()) wrong(key, expected, v);
      out.push_back(e.get<T>());
    }
    return out;
  }

  const nlohmann::json& j_;
  std::string where_;
};

}  // namespace grpo::io
