#include "detail/report_table.hpp"

#include "detail/report_format.hpp"

#include <stdexcept>

namespace grpo::detail {
namespace {

bool in_markdown(const Column& c) { return c.in != In::kHtml; }
bool in_html(const Column& c) { return c.in != In::kMarkdown; }

std::string with_class(const char* tag, const std::string& cls) {
  return cls.empty() ? std::string("<") + tag + ">" : std::string("<") + tag + " class=\"" + cls + "\">";
}

void check_shape(const Table& t) {
  for (std::size_t r = 0; r < t.rows.size(); ++r)
    if (t.rows[r].cells.size() != t.columns.size())
      throw std::logic_error("report table: row " + std::to_string(r) + " has " + std::to_string(t.rows[r].cells.size()) +
                             " cells for " + std::to_string(t.columns.size()) + " columns");
}

}  // namespace

std::string markdown_table(const Table& t) {
  check_shape(t);
  std::string head = "|", rule = "|";
  for (const auto& c : t.columns) {
    if (!in_markdown(c)) continue;
    head += c.header.empty() ? " |" : " " + md_cell(c.header) + " |";
    rule += c.align == kLeft ? "---|" : "---:|";
  }
  std::string out = head + "\n" + rule + "\n";
  for (const auto& row : t.rows) {
    out += "|";
    for (std::size_t i = 0; i < t.columns.size(); ++i)
      if (in_markdown(t.columns[i])) out += " " + md_cell(row.cells[i].text) + " |";
    out += "\n";
  }
  return out;
}

std::string html_table(const Table& t) {
  check_shape(t);
  std::string out = "<table><thead><tr>";
  std::size_t html_columns = 0;
  for (const auto& c : t.columns) {
    if (!in_html(c)) continue;
    ++html_columns;
    out += with_class("th", c.th_class) + (c.html_header ? *c.html_header : html_escape(c.header)) + "</th>";
  }
  out += "</tr></thead><tbody>\n";
  std::vector<int> covered(t.columns.size(), 0);  // rows still covered by a cell above (rowspan)
  for (const auto& row : t.rows) {
    out += with_class("tr", row.html_class);
    for (std::size_t i = 0; i < t.columns.size(); ++i) {
      const auto& col = t.columns[i];
      if (!in_html(col)) continue;
      if (covered[i] > 0) {
        --covered[i];
        continue;
      }
      const auto& cell = row.cells[i];
      std::string open = with_class("td", col.td_class);
      if (cell.rowspan > 1) {
        open.insert(open.size() - 1, " rowspan=\"" + std::to_string(cell.rowspan) + "\"");
        covered[i] = cell.rowspan - 1;
      }
      out += open + (cell.html ? *cell.html : html_escape(cell.text)) + "</td>";
    }
    out += "</tr>\n";
  }
  if (t.rows.empty() && !t.empty_html.empty())
    out += "<tr><td class=\"l empty\" colspan=\"" + std::to_string(html_columns) + "\">" + t.empty_html + "</td></tr>\n";
  return out + "</tbody></table>";
}

}  // namespace grpo::detail
