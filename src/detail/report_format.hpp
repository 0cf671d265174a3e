#pragma once
// Private: the text formatting both reports share (grpo report for logs, for studies): numbers,
// Markdown table cells, HTML escaping, the HTML's cards and bars.

#include "detail/text_util.hpp"  // fixed

#include <algorithm>
#include <cstdio>
#include <optional>
#include <string>

namespace grpo::detail {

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

/// A figure's card: `key` above `value`, `detail` below (all HTML markup already). A long value
/// ("70% \u2192 94%") is set smaller so that it stays on one line.
inline std::string html_card(const std::string& key, const std::string& value, const std::string& detail = "") {
  const bool long_value = value.size() > 9;
  std::string s = "<div class=\"card\"><div class=\"k\">" + key + "</div><div class=\"v" + (long_value ? " long" : "") +
                  "\">" + value + "</div>";
  if (!detail.empty()) s += "<div class=\"d\">" + detail + "</div>";
  return s + "</div>\n";
}

/// A share in [0, 1] as a horizontal bar ("" for none); `truth`: the tutor's colour.
inline std::string html_bar(const std::optional<double>& v, bool truth = false) {
  if (!v) return "";
  return std::string("<span class=\"bar") + (truth ? " true" : "") + "\"><i style=\"width:" +
         fixed(std::clamp(*v, 0.0, 1.0) * 100.0, 1) + "%\"></i></span>";
}

}  // namespace grpo::detail
