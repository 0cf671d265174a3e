#pragma once
// Private: the reports' tables (grpo report for logs, for studies), built once and rendered to
// Markdown and to HTML. A column may be in one format only (the HTML's bars, the Markdown's
// joined cells); a cell may carry HTML markup of its own (a tag, a swatch) and span rows in HTML
// (the rows it covers still hold a cell, which Markdown writes).
//
//     Table t{{{"Emotion", kLeft, "l", "name"}, {"Shown"}}, {}};
//     t.rows.push_back({{{"Joy"}, {"3"}}});
//     markdown_table(t);  // "| Emotion | Shown |\n|---|---:|\n| Joy | 3 |\n"
//     html_table(t);      // "<table><thead><tr><th class=\"l\">Emotion</th><th>Shown</th></tr></thead><tbody>\n"
//                         // "<tr><td class=\"name\">Joy</td><td>3</td></tr>\n</tbody></table>"

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace grpo::detail {

/// Which formats a column is written in.
enum class In { kBoth, kMarkdown, kHtml };

/// Markdown alignment of a column.
enum Align { kRight, kLeft };

struct Column {
  Column(std::string header_, Align align_ = kRight, std::string th_class_ = "", std::string td_class_ = "",
         In in_ = In::kBoth, std::optional<std::string> html_header_ = std::nullopt)
      : header(std::move(header_)), align(align_), th_class(std::move(th_class_)), td_class(std::move(td_class_)), in(in_),
        html_header(std::move(html_header_)) {}
  std::string header;                      ///< Markdown (escaped; "" writes "| |") and HTML (escaped) header
  Align align = kRight;                    ///< Markdown: "---:" or "---"
  std::string th_class;                    ///< HTML header cell's class ("" none)
  std::string td_class;                    ///< HTML body cells' class ("" none)
  In in = In::kBoth;
  std::optional<std::string> html_header;  ///< HTML markup instead of the escaped header
};

struct Cell {
  Cell(std::string text_ = "", std::optional<std::string> html_ = std::nullopt, int rowspan_ = 1)
      : text(std::move(text_)), html(std::move(html_)), rowspan(rowspan_) {}
  std::string text;                 ///< Markdown (escaped) and HTML (escaped) content
  std::optional<std::string> html;  ///< HTML markup instead of the escaped text
  int rowspan = 1;                  ///< HTML: the cell covers this many rows (from this one down)
};

struct Row {
  Row(std::vector<Cell> cells_ = {}, std::string html_class_ = "") : cells(std::move(cells_)), html_class(std::move(html_class_)) {}
  std::vector<Cell> cells;  ///< one per column, in every format
  std::string html_class;   ///< HTML row class ("" none)
};

struct Table {
  Table(std::vector<Column> columns_ = {}, std::vector<Row> rows_ = {}, std::string empty_html_ = "")
      : columns(std::move(columns_)), rows(std::move(rows_)), empty_html(std::move(empty_html_)) {}
  std::vector<Column> columns;
  std::vector<Row> rows;
  std::string empty_html;  ///< HTML: with no rows, one row of this text across every column ("" none)
};

/// A count's cell.
inline Cell count_cell(std::size_t n) { return {std::to_string(n)}; }

/// Header, alignment line and one line per row, each ending in '\n'.
std::string markdown_table(const Table& t);
/// `<table><thead>...</thead><tbody>\n`, a line per row, `</tbody></table>` (no newline after).
std::string html_table(const Table& t);

}  // namespace grpo::detail
