#pragma once
// Private: the style sheet the HTML reports share (grpo report for logs and for studies): colours,
// cards, tables, bars and chart text. Each page appends its own rules.

namespace grpo::detail {

inline const char* report_base_css() {
  return R"css(
:root{--fg:#1d2530;--muted:#5f6b7a;--line:#e3e7ed;--bg:#f4f6f9;--card:#fff;--blue:#2563eb;--orange:#ea8a0b;--green:#15803d;--red:#c2410c;--hl:#eef4ff}
*{box-sizing:border-box}
body{margin:0;background:var(--bg);color:var(--fg);font:15px/1.55 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue","DejaVu Sans",Arial,sans-serif}
main{max-width:1120px;margin:0 auto;padding:36px 28px 60px}
header h1{font-size:28px;line-height:1.2;margin:0 0 6px;letter-spacing:-.01em}
header .sub{color:var(--muted);margin:0 0 22px;word-break:break-all}
.cards{display:grid;grid-template-columns:repeat(auto-fit,minmax(160px,1fr));gap:12px;margin:0 0 22px}
.card{background:var(--card);border:1px solid var(--line);border-radius:10px;padding:14px 16px}
.card .k{color:var(--muted);font-size:12px;text-transform:uppercase;letter-spacing:.05em}
.card .v{font-size:24px;font-weight:650;margin-top:2px;font-variant-numeric:tabular-nums;white-space:nowrap}
.card .v.long{font-size:20px;line-height:36px}
.card .d{color:var(--muted);font-size:13px}
section h2{font-size:18px;margin:0 0 4px}
section p.note{color:var(--muted);margin:0 0 14px;font-size:14px}
.chart{width:100%;height:auto;display:block;margin:6px 0 4px}
.chart .tick{font-size:12px;fill:#5f6b7a}
.chart .axis{font-size:13px;fill:#1d2530;font-weight:600}
.chart .legend{font-size:13px;fill:#1d2530}
table{border-collapse:collapse;width:100%;font-variant-numeric:tabular-nums;font-size:14px}
th,td{padding:6px 10px;border-bottom:1px solid var(--line);text-align:right;vertical-align:top}
th.l,td.l{text-align:left}
tr.hl td{background:var(--hl)}
.tag{display:inline-block;font-size:11px;font-weight:650;color:var(--blue);background:#dbe7ff;border-radius:4px;padding:0 6px;margin-left:6px;text-transform:uppercase;letter-spacing:.04em}
.bar i{display:block;height:100%;background:var(--blue);border-radius:5px}
.empty{color:var(--muted);font-style:italic}
footer{color:var(--muted);font-size:12px;text-align:center;margin-top:26px}
)css";
}

}  // namespace grpo::detail
