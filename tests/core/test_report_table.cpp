// The reports' table model (src/detail/report_table.hpp, private to grpo::reports): one table
// written as Markdown and as HTML, with columns of one format only, cells with markup of their own,
// rows spanned in HTML, escaping in both formats, and a row of the wrong width refused.

#include "detail/report_table.hpp"

#include <doctest/doctest.h>

#include <stdexcept>

using grpo::detail::Cell;
using grpo::detail::Column;
using grpo::detail::html_table;
using grpo::detail::In;
using grpo::detail::kLeft;
using grpo::detail::kRight;
using grpo::detail::markdown_table;
using grpo::detail::Row;
using grpo::detail::Table;

TEST_CASE("report table: one table, two formats") {
  Table t{{{"Item", kLeft, "l", "name"},
           {"n"},
           {"Dist", kLeft, "", "", In::kMarkdown},
           {"Bar", kLeft, "l", "l", In::kHtml},
           {"W-", kRight, "", "", In::kBoth, "W&minus;"}},
          {}};
  t.rows.push_back({{Cell{"a|b", "<b>a|b</b>", 2}, {"1"}, {"1 / 2"}, {"", "<i></i>"}, {"<0.001"}}, "first"});
  t.rows.push_back({{{""}, {"2"}, {"3 / 4"}, {""}, {"x & y"}}});

  CHECK(markdown_table(t) ==
        "| Item | n | Dist | W- |\n"
        "|---|---:|---|---:|\n"
        "| a\\|b | 1 | 1 / 2 | <0.001 |\n"
        "|  | 2 | 3 / 4 | x & y |\n");
  CHECK(html_table(t) ==
        "<table><thead><tr><th class=\"l\">Item</th><th>n</th><th class=\"l\">Bar</th><th>W&minus;</th></tr></thead><tbody>\n"
        "<tr class=\"first\"><td class=\"name\" rowspan=\"2\"><b>a|b</b></td><td>1</td><td class=\"l\"><i></i></td><td>&lt;0.001</td></tr>\n"
        "<tr><td>2</td><td class=\"l\"></td><td>x &amp; y</td></tr>\n"
        "</tbody></table>");
}

TEST_CASE("report table: no rows, an empty header, a row of the wrong width") {
  Table t{{{"", kLeft, "l", "l"}, {"Shown"}, {"Bar", kLeft, "l", "l", In::kHtml}}, {}, "No turns."};
  CHECK(markdown_table(t) == "| | Shown |\n|---|---:|\n");
  CHECK(html_table(t) ==
        "<table><thead><tr><th class=\"l\"></th><th>Shown</th><th class=\"l\">Bar</th></tr></thead><tbody>\n"
        "<tr><td class=\"l empty\" colspan=\"3\">No turns.</td></tr>\n</tbody></table>");
  t.rows.push_back({{{"Joy"}, {"3"}}});
  CHECK_THROWS_WITH_AS(markdown_table(t), "report table: row 0 has 2 cells for 3 columns", std::logic_error);
  CHECK_THROWS_AS(html_table(t), std::logic_error);
}
