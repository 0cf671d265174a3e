#pragma once
// Private: the text formatting both reports share (grpo report for logs, for studies): numbers,
// Markdown table cells, HTML escaping.

#include <cstdio>
#include <optional>
#include <string>

namespace grpo::detail {

/// `v` with `digits` decimals ("%.*f").
inline std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

/// A share as a percentage with its sign ("74.0%"), or "-".
inline std::string pct_sign(const std::optional<double>& v, int digits = 1) {
  return v ? fixed(*v * 100.0, digits) + "%" : "-";
}

/// Text inside a Markdown table cell: no pipes, no line breaks.
inline std::string md_cell(const std::string& s) {
  std::string out;
  for (const char c : s) {
    if (c == '|') out += "\\|";
    else if (c == '\n' || c == '\r') out += ' ';
    else out += c;
  }
  return out;
}

/// Text inside HTML (element content or a quoted attribute).
inline std::string html_escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace grpo::detail
