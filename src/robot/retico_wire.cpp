#include "grpo/robot/retico_wire.hpp"

#include "detail/text_util.hpp"

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <stdexcept>

namespace grpo::robot {
namespace {

constexpr std::string_view kSeparator = "_!_";

void append_python_string(std::string& out, const std::string& s) {
  // nlohmann's ASCII-only dump escapes as Python does: \" \\ \n \r \t \b \f, other control
  // characters and every non-ASCII code point as \u00xx / \uxxxx (surrogate pairs above the BMP).
  try {
    out += nlohmann::json(s).dump(-1, ' ', /*ensure_ascii=*/true, nlohmann::json::error_handler_t::strict);
  } catch (const nlohmann::json::exception&) {
    throw std::invalid_argument("a Retico frame's text is not valid UTF-8");
  }
}

// Python's repr of a float: the shortest digits that read back, fixed notation when the decimal
// exponent is in [-4, 16), else d.ddde+XX (at least two exponent digits).
std::string python_float_repr(double d) {
  if (!std::isfinite(d)) throw std::invalid_argument("a Retico payload cannot hold NaN or infinity");
  if (d == 0) return std::signbit(d) ? "-0.0" : "0.0";
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, d, std::chars_format::scientific);
  std::string sci(buf, r.ptr);  // "-1.2345e+05"
  const auto e_pos = sci.find('e');
  const int exponent = std::stoi(sci.substr(e_pos + 1));
  std::string sign = sci[0] == '-' ? "-" : "";
  std::string digits;
  for (std::size_t i = sign.size(); i < e_pos; ++i)
    if (sci[i] != '.') digits += sci[i];
  if (exponent >= -4 && exponent < 16) {
    std::string fixed;
    if (exponent < 0) {
      fixed = "0." + std::string(static_cast<std::size_t>(-exponent - 1), '0') + digits;
    } else if (static_cast<std::size_t>(exponent) + 1 >= digits.size()) {
      fixed = digits + std::string(static_cast<std::size_t>(exponent) + 1 - digits.size(), '0') + ".0";
    } else {
      fixed = digits.substr(0, static_cast<std::size_t>(exponent) + 1) + "." + digits.substr(static_cast<std::size_t>(exponent) + 1);
    }
    return sign + fixed;
  }
  std::string mantissa = digits.substr(0, 1) + (digits.size() > 1 ? "." + digits.substr(1) : "");
  char exp_text[16];
  std::snprintf(exp_text, sizeof exp_text, "e%c%02d", exponent < 0 ? '-' : '+', std::abs(exponent));
  return sign + mantissa + exp_text;
}

void dump(std::string& out, const nlohmann::ordered_json& v) {
  if (v.is_object()) {
    out += '{';
    bool first = true;
    for (const auto& item : v.items()) {
      if (!first) out += ", ";
      first = false;
      append_python_string(out, item.key());
      out += ": ";
      dump(out, item.value());
    }
    out += '}';
  } else if (v.is_array()) {
    out += '[';
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (i) out += ", ";
      dump(out, v[i]);
    }
    out += ']';
  } else if (v.is_string()) {
    append_python_string(out, v.get<std::string>());
  } else if (v.is_number_float()) {
    out += python_float_repr(v.get<double>());
  } else {
    out += v.dump();  // null, true, false, integers: the same in both
  }
}

}  // namespace

const char* update_type_name(UpdateType t) {
  switch (t) {
    case UpdateType::kAdd: return "UpdateType.ADD";
    case UpdateType::kUpdate: return "UpdateType.UPDATE";
    case UpdateType::kRevoke: return "UpdateType.REVOKE";
    case UpdateType::kCommit: return "UpdateType.COMMIT";
  }
  return "";
}

UpdateType parse_update_type(std::string_view name) {
  for (auto t : {UpdateType::kAdd, UpdateType::kUpdate, UpdateType::kRevoke, UpdateType::kCommit})
    if (name == update_type_name(t)) return t;
  throw std::invalid_argument("unknown update_type '" + std::string(name.substr(0, 40)) +
                              "' (UpdateType.ADD, UpdateType.UPDATE, UpdateType.REVOKE or UpdateType.COMMIT)");
}

std::string python_json_dumps(const nlohmann::ordered_json& value) {
  std::string out;
  dump(out, value);
  return out;
}

ReticoMessage parse_retico_frame(std::string_view frame) {
  const auto sep = frame.find(kSeparator);
  if (sep == std::string_view::npos) throw std::invalid_argument("Retico frame without the '_!_' separator");
  if (sep == 0) throw std::invalid_argument("Retico frame with an empty topic");
  ReticoMessage m;
  m.topic = std::string(frame.substr(0, sep));
  nlohmann::ordered_json j;
  try {
    j = nlohmann::ordered_json::parse(frame.substr(sep + kSeparator.size()));
  } catch (const nlohmann::json::exception&) {
    throw std::invalid_argument("Retico frame on topic '" + detail::printable(m.topic) + "': the part after '_!_' is not JSON");
  }
  if (!j.is_object()) throw std::invalid_argument("Retico frame on topic '" + detail::printable(m.topic) + "': not a JSON object");
  if (!j.contains("update_type") || !j["update_type"].is_string())
    throw std::invalid_argument("Retico frame on topic '" + detail::printable(m.topic) + "': no update_type");
  if (!j.contains("message")) throw std::invalid_argument("Retico frame on topic '" + detail::printable(m.topic) + "': no message");
  m.update_type = parse_update_type(j["update_type"].get<std::string>());
  m.message = j["message"];
  if (j.contains("originatingTime")) {
    if (!j["originatingTime"].is_string())
      throw std::invalid_argument("Retico frame on topic '" + detail::printable(m.topic) + "': originatingTime is not a string");
    m.originating_time = j["originatingTime"].get<std::string>();
  }
  return m;
}

std::string format_retico_frame(const ReticoMessage& m) {
  if (m.topic.empty()) throw std::invalid_argument("a Retico frame needs a topic");
  if (m.topic.find(kSeparator) != std::string::npos)
    throw std::invalid_argument("Retico topic '" + detail::printable(m.topic) + "' holds '_!_', which Retico's reader cannot split");
  std::string body = "{\"originatingTime\": ";
  append_python_string(body, m.originating_time.empty() ? retico_time_now() : m.originating_time);
  body += ", \"message\": ";
  dump(body, m.message);
  body += ", \"update_type\": \"";
  body += update_type_name(m.update_type);
  body += "\"}";
  if (body.find(kSeparator) != std::string::npos)
    throw std::invalid_argument("a Retico payload must not hold '_!_' (Retico's reader splits on it and dies)");
  auto frame = m.topic + std::string(kSeparator) + body;
  // A topic ending in "_" or "_!" would move the first separator into the topic.
  if (frame.find(kSeparator) != m.topic.size() || frame.find(kSeparator, m.topic.size() + 1) != std::string::npos)
    throw std::invalid_argument("Retico topic '" + detail::printable(m.topic) + "' would not split where it ends");
  return frame;
}

std::string retico_time_now() {
  const auto now = std::chrono::system_clock::now();
  const auto t = std::chrono::system_clock::to_time_t(now);
  const auto micros =
      std::chrono::duration_cast<std::chrono::microseconds>(now.time_since_epoch()).count() % 1000000;
  std::tm local{};
  localtime_r(&t, &local);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%06lld", local.tm_year + 1900, local.tm_mon + 1,
                local.tm_mday, local.tm_hour, local.tm_min, local.tm_sec, static_cast<long long>(micros));
  return buf;
}

}  // namespace grpo::robot
