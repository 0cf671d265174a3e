#include "grpo/study/study_report.hpp"

#include "grpo/study/design.hpp"
#include "detail/report_css.hpp"
#include "detail/report_format.hpp"
#include "detail/report_table.hpp"
#include "io/file_util.hpp"
#include "io/json_fields.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>

namespace grpo::study {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using ojson = nlohmann::ordered_json;
using namespace grpo::detail;  // the reports' formatting (report_format.hpp) and tables (report_table.hpp)

// Strict field access; every message starts with the file ("STUDY/study.json: participant 3: ...").
using Obj = io::JsonFields;

json read_json_file(const fs::path& path) {
  const std::string text = io::read_text_file(path.string());
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) throw std::runtime_error(path.string() + ": not valid JSON");
  return j;
}

bool valid_participant_id(const std::string& id) {
  if (id.empty() || id[0] == '.') return false;  // no "", ".", "..", hidden names: it is a directory name
  return std::all_of(id.begin(), id.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
  });
}

std::optional<double> ratio(std::size_t num, std::size_t den) {
  if (den == 0) return std::nullopt;
  return static_cast<double>(num) / static_cast<double>(den);
}

std::optional<double> mean_of(const std::vector<double>& v) {
  if (v.empty()) return std::nullopt;
  double s = 0;
  for (const double x : v) s += x;
  return s / static_cast<double>(v.size());
}

// Sample standard deviation (n - 1).
std::optional<double> sd_of(const std::vector<double>& v) {
  if (v.size() < 2) return std::nullopt;
  const double m = *mean_of(v);
  double ss = 0;
  for (const double x : v) ss += (x - m) * (x - m);
  return std::sqrt(ss / static_cast<double>(v.size() - 1));
}

std::optional<double> median_of(std::vector<double> v) {
  if (v.empty()) return std::nullopt;
  std::sort(v.begin(), v.end());
  const std::size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : (v[h - 1] + v[h]) / 2.0;
}

std::vector<std::string> scale_values(Scale scale) {
  if (scale == Scale::Likert5) return {"1", "2", "3", "4", "5"};
  if (scale == Scale::AgreeNeutralDisagree) return {"agree", "neutral", "disagree"};
  return {};
}

// The distribution key of a (checked, non-null) answer.
std::string value_key(const Item& item, const json& answer) {
  if (item.scale == Scale::Likert5) return std::to_string(answer.get<long long>());
  return answer.get<std::string>();
}

// The answer to `item` in a session, or null.
const json& answer_of(const StudySession& s, const std::string& item) {
  static const json null;
  if (!s.present) return null;
  const auto it = s.answers.find(item);
  return it == s.answers.end() ? null : *it;
}

void read_study_json(const fs::path& path, StudyReport& r) {
  const json j = read_json_file(path);
  const Obj top(j, path.string());
  const auto& version = top.need("version");
  if (!version.is_number_integer() || version.get<long long>() != 1)
    top.fail("unsupported version " + version.dump() + " (this build reads version 1)");
  r.name = top.string("name");

  const auto& conditions = top.array("conditions");
  if (conditions.size() < 2) top.fail("a study needs at least 2 conditions, got " + std::to_string(conditions.size()));
  for (std::size_t i = 0; i < conditions.size(); ++i) {
    const Obj c(conditions[i], path.string() + ": condition " + std::to_string(i + 1));
    StudyCondition sc;
    sc.name = c.string("name");
    if (sc.name.empty()) c.fail("\"name\" must not be empty");
    for (const auto& other : r.conditions)
      if (other.name == sc.name) c.fail("duplicate condition name \"" + sc.name + "\"");
    sc.policy = c.maybe_string("policy");
    sc.adapters = c.maybe_string("adapters");
    sc.state = c.maybe_string("state");
    r.conditions.push_back(std::move(sc));
  }

  r.questionnaire = parse_questionnaire(top.need("questionnaire"), path.string() + ": questionnaire");
  if (top.has("imbalance")) r.imbalance = top.string("imbalance");

  const auto k = static_cast<long long>(r.conditions.size());
  std::set<std::string> ids;
  const auto& participants = top.array("participants");
  for (std::size_t i = 0; i < participants.size(); ++i) {
    const Obj p(participants[i], path.string() + ": participant " + std::to_string(i + 1));
    StudyParticipant sp;
    sp.id = p.string("id");
    if (!valid_participant_id(sp.id))
      p.fail("id \"" + sp.id + "\" must be letters, digits, '_', '-' or '.' (not starting with '.')");
    if (!ids.insert(sp.id).second) p.fail("duplicate participant id \"" + sp.id + "\"");
    const auto& order = p.array("order");
    std::vector<char> seen(static_cast<std::size_t>(k), 0);
    for (const auto& c : order) {
      if (!c.is_number_integer() || c.get<long long>() < 0 || c.get<long long>() >= k)
        p.fail("\"order\" must list condition indices 0.." + std::to_string(k - 1) + ", got " + c.dump());
      const auto at = static_cast<std::size_t>(c.get<long long>());
      if (seen[at]) p.fail("\"order\" lists condition " + c.dump() + " twice");
      seen[at] = 1;
      sp.order.push_back(c.get<int>());
    }
    if (sp.order.size() != static_cast<std::size_t>(k))
      p.fail("\"order\" must list all " + std::to_string(k) + " conditions, got " + std::to_string(sp.order.size()));
    const long long seq = p.integer("sequence");
    if (seq < 0) p.fail("\"sequence\" must be at least 0, got " + std::to_string(seq));
    sp.sequence = static_cast<int>(seq);
    r.participants.push_back(std::move(sp));
  }
}

void read_session(const fs::path& path, const StudyReport& r, const StudyParticipant& p, StudySession& s) {
  const json j = read_json_file(path);
  const Obj o(j, path.string());
  const std::string who = o.string("participant");
  if (who != p.id) o.fail("\"participant\" is \"" + who + "\", expected \"" + p.id + "\"");
  const long long session = o.integer("session");
  if (session != s.session) o.fail("\"session\" is " + std::to_string(session) + ", expected " + std::to_string(s.session));
  const long long condition = o.integer("condition");
  if (condition != s.condition)
    o.fail("\"condition\" is " + std::to_string(condition) + ", but study.json's order for " + p.id + " puts condition " +
           std::to_string(s.condition) + " at session " + std::to_string(s.session));
  if (o.has("label")) s.label = o.string("label");
  s.started = o.maybe_string("started");
  s.finished = o.maybe_string("finished");
  s.turns = o.count("turns");
  s.answered = o.count("answered");
  s.approved = o.count("approved");
  if (s.answered > s.turns)
    o.fail("\"answered\" (" + std::to_string(s.answered) + ") is more than \"turns\" (" + std::to_string(s.turns) + ")");
  if (s.approved > s.answered)
    o.fail("\"approved\" (" + std::to_string(s.approved) + ") is more than \"answered\" (" +
           std::to_string(s.answered) + ")");
  s.approval = ratio(s.approved, s.answered);
  if (o.has("answers")) {
    const auto& answers = o.need("answers");
    if (!answers.is_object()) o.wrong("answers", "an object", answers);
    for (auto it = answers.begin(); it != answers.end(); ++it) {
      const Item* item = r.questionnaire.find(it.key());
      if (!item) o.fail("answers: no item \"" + it.key() + "\" in the study's questionnaire");
      try {
        check_answer(*item, it.value());
      } catch (const std::invalid_argument& e) {
        o.fail(std::string("answers: ") + e.what());
      }
    }
    s.answers = answers;
  }
  s.present = true;
}

}  // namespace

bool StudyParticipant::complete() const {
  return std::all_of(sessions.begin(), sessions.end(), [](const StudySession& s) { return s.present; });
}

StudyReport compute_study_report(const std::string& study_dir) {
  StudyReport r;
  r.source = study_dir;
  const fs::path dir(study_dir);
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw std::runtime_error(study_dir + ": not a directory");
  const fs::path study_json = dir / "study.json";
  if (!fs::is_regular_file(study_json, ec))
    throw std::runtime_error(study_json.string() + ": " + (fs::exists(study_json, ec) ? "not a regular file" : "no such file"));
  read_study_json(study_json, r);

  const std::size_t k = r.conditions.size();
  for (auto& p : r.participants) {
    for (std::size_t pos = 0; pos < k; ++pos) {
      StudySession s;
      s.session = static_cast<int>(pos + 1);
      s.condition = p.order[pos];
      s.label = blind_label(static_cast<int>(pos));
      const fs::path file = dir / p.id / ("session-" + std::to_string(pos + 1) + ".json");
      if (fs::exists(file, ec)) {
        if (!fs::is_regular_file(file, ec)) throw std::runtime_error(file.string() + ": not a regular file");
        read_session(file, r, p, s);
      }
      r.expected_sessions++;
      if (s.present) {
        r.present_sessions++;
        auto& c = r.conditions[static_cast<std::size_t>(s.condition)];
        c.sessions++;
        c.turns += s.turns;
        c.answered += s.answered;
        c.approved += s.approved;
      }
      p.sessions.push_back(std::move(s));
    }
    r.complete_participants += p.complete();
  }
  for (auto& c : r.conditions) c.approval = ratio(c.approved, c.answered);

  // Per item and condition.
  for (const auto& item : r.questionnaire.items()) {
    ItemSummary summary;
    summary.item = item;
    for (std::size_t c = 0; c < k; ++c) {
      ItemConditionStats st;
      st.condition = static_cast<int>(c);
      std::vector<double> values;
      std::map<std::string, std::size_t> counts;
      for (const auto& p : r.participants)
        for (const auto& s : p.sessions) {
          if (s.condition != static_cast<int>(c)) continue;
          const json& a = answer_of(s, item.id);
          if (a.is_null()) continue;
          if (item.numeric()) {
            values.push_back(*numeric_value(item, a));
            counts[value_key(item, a)]++;
          } else if (!a.get<std::string>().empty()) {
            st.n++;
          }
        }
      if (item.numeric()) {
        st.n = values.size();
        st.mean = mean_of(values);
        st.sd = sd_of(values);
        st.median = median_of(values);
        for (const auto& v : scale_values(item.scale)) st.distribution.emplace_back(v, counts[v]);
      }
      summary.conditions.push_back(std::move(st));
    }
    r.items.push_back(std::move(summary));
  }

  // Order effects and paired tests of the numeric items.
  for (const auto& item : r.questionnaire.items()) {
    if (!item.numeric()) continue;
    OrderEffect oe;
    oe.item = item.id;
    std::vector<std::vector<double>> at(k);
    std::vector<std::vector<std::vector<double>>> cond_at(k, std::vector<std::vector<double>>(k));
    for (const auto& p : r.participants)
      for (const auto& s : p.sessions) {
        const json& a = answer_of(s, item.id);
        if (a.is_null()) continue;
        const double v = *numeric_value(item, a);
        at[static_cast<std::size_t>(s.session - 1)].push_back(v);
        cond_at[static_cast<std::size_t>(s.condition)][static_cast<std::size_t>(s.session - 1)].push_back(v);
      }
    const auto stats = [](int position, const std::vector<double>& v) {
      return PositionStats{position, v.size(), mean_of(v)};
    };
    for (std::size_t pos = 0; pos < k; ++pos) oe.positions.push_back(stats(static_cast<int>(pos + 1), at[pos]));
    for (std::size_t c = 0; c < k; ++c) {
      std::vector<PositionStats> row;
      for (std::size_t pos = 0; pos < k; ++pos) row.push_back(stats(static_cast<int>(pos + 1), cond_at[c][pos]));
      oe.by_condition.push_back(std::move(row));
    }
    r.order_effects.push_back(std::move(oe));

    for (std::size_t a = 0; a < k; ++a)
      for (std::size_t b = a + 1; b < k; ++b) {
        std::vector<double> x, y;
        for (const auto& p : r.participants) {
          const json* va = nullptr;
          const json* vb = nullptr;
          for (const auto& s : p.sessions) {
            if (s.condition == static_cast<int>(a)) va = &answer_of(s, item.id);
            if (s.condition == static_cast<int>(b)) vb = &answer_of(s, item.id);
          }
          if (!va || !vb || va->is_null() || vb->is_null()) continue;
          x.push_back(*numeric_value(item, *va));
          y.push_back(*numeric_value(item, *vb));
        }
        PairedTest t;
        t.item = item.id;
        t.a = static_cast<int>(a);
        t.b = static_cast<int>(b);
        t.pairs = x.size();
        t.mean_a = mean_of(x);
        t.mean_b = mean_of(y);
        t.result = wilcoxon_signed_rank(x, y);
        r.tests.push_back(std::move(t));
      }
  }

  // Text answers, by condition, then participant.
  for (std::size_t c = 0; c < k; ++c)
    for (const auto& p : r.participants)
      for (const auto& s : p.sessions) {
        if (s.condition != static_cast<int>(c)) continue;
        for (const auto& item : r.questionnaire.items()) {
          if (item.numeric()) continue;
          const json& a = answer_of(s, item.id);
          if (a.is_null() || a.get<std::string>().empty()) continue;
          r.text_answers.push_back({item.id, s.condition, p.id, s.session, a.get<std::string>()});
        }
      }
  return r;
}

// ---------------------------------------------------------------------------------------------
// JSON

namespace {

ojson opt(const std::optional<double>& v) { return v && std::isfinite(*v) ? ojson(*v) : ojson(nullptr); }
ojson opt(const std::optional<std::string>& v) { return v ? ojson(*v) : ojson(nullptr); }

ojson positions_json(const std::vector<PositionStats>& v) {
  ojson a = ojson::array();
  for (const auto& p : v) a.push_back({{"position", p.position}, {"n", p.n}, {"mean", opt(p.mean)}});
  return a;
}

}  // namespace

std::string to_json(const StudyReport& r) {
  ojson j;
  j["version"] = 1;
  j["source"] = r.source;
  j["name"] = r.name;
  j["conditions"] = ojson::array();
  for (std::size_t i = 0; i < r.conditions.size(); ++i) {
    const auto& c = r.conditions[i];
    j["conditions"].push_back({{"index", i},
                               {"name", c.name},
                               {"policy", opt(c.policy)},
                               {"adapters", opt(c.adapters)},
                               {"state", opt(c.state)},
                               {"sessions", c.sessions},
                               {"turns", c.turns},
                               {"answered", c.answered},
                               {"approved", c.approved},
                               {"approval", opt(c.approval)}});
  }
  ojson missing = ojson::array();
  for (const auto& p : r.participants)
    for (const auto& s : p.sessions)
      if (!s.present) missing.push_back({{"participant", p.id}, {"session", s.session}, {"condition", s.condition}});
  j["design"] = {{"participants", r.participants.size()}, {"complete", r.complete_participants},
                 {"expected_sessions", r.expected_sessions}, {"sessions", r.present_sessions},
                 {"missing", std::move(missing)}, {"imbalance", r.imbalance}};
  j["participants"] = ojson::array();
  for (const auto& p : r.participants) {
    ojson sessions = ojson::array();
    for (const auto& s : p.sessions) {
      ojson e = {{"session", s.session}, {"condition", s.condition}, {"label", s.label}, {"present", s.present}};
      if (s.present) {
        e["turns"] = s.turns;
        e["answered"] = s.answered;
        e["approved"] = s.approved;
        e["approval"] = opt(s.approval);
        e["started"] = opt(s.started);
        e["finished"] = opt(s.finished);
      }
      sessions.push_back(std::move(e));
    }
    j["participants"].push_back(
        {{"id", p.id}, {"sequence", p.sequence}, {"order", p.order}, {"sessions", std::move(sessions)}});
  }
  j["items"] = ojson::array();
  for (const auto& it : r.items) {
    ojson conds = ojson::array();
    for (const auto& c : it.conditions) {
      ojson e = {{"condition", c.condition}, {"n", c.n}};
      if (it.item.numeric()) {
        e["mean"] = opt(c.mean);
        e["sd"] = opt(c.sd);
        e["median"] = opt(c.median);
        ojson dist = ojson::object();
        for (const auto& [v, n] : c.distribution) dist[v] = n;
        e["distribution"] = std::move(dist);
      }
      conds.push_back(std::move(e));
    }
    j["items"].push_back({{"id", it.item.id},
                          {"text", it.item.text},
                          {"scale", scale_name(it.item.scale)},
                          {"label", it.item.label()},
                          {"conditions", std::move(conds)}});
  }
  j["order_effects"] = ojson::array();
  for (const auto& oe : r.order_effects) {
    ojson by = ojson::array();
    for (std::size_t c = 0; c < oe.by_condition.size(); ++c)
      by.push_back({{"condition", c}, {"positions", positions_json(oe.by_condition[c])}});
    j["order_effects"].push_back({{"item", oe.item}, {"positions", positions_json(oe.positions)}, {"by_condition", by}});
  }
  j["tests"] = ojson::array();
  for (const auto& t : r.tests) {
    const bool any = t.pairs > 0;
    const auto& w = t.result;
    j["tests"].push_back({{"item", t.item},
                          {"a", t.a},
                          {"b", t.b},
                          {"pairs", t.pairs},
                          {"mean_a", opt(t.mean_a)},
                          {"mean_b", opt(t.mean_b)},
                          {"nonzero", any ? ojson(w.nonzero) : ojson(nullptr)},
                          {"w_plus", any ? ojson(w.w_plus) : ojson(nullptr)},
                          {"w_minus", any ? ojson(w.w_minus) : ojson(nullptr)},
                          {"statistic", any ? ojson(w.statistic) : ojson(nullptr)},
                          {"z", any ? opt(w.z) : ojson(nullptr)},
                          {"p_value", any ? ojson(w.p_value) : ojson(nullptr)},
                          {"method", any ? ojson(w.method) : ojson(nullptr)}});
  }
  j["text_answers"] = ojson::array();
  for (const auto& a : r.text_answers)
    j["text_answers"].push_back({{"item", a.item},
                                 {"condition", a.condition},
                                 {"participant", a.participant},
                                 {"session", a.session},
                                 {"text", a.text}});
  return j.dump(2, ' ', false, ojson::error_handler_t::replace) + "\n";
}

// ---------------------------------------------------------------------------------------------
// Shared formatting

namespace {


std::string num(const std::optional<double>& v, int digits = 2) { return v && std::isfinite(*v) ? fixed(*v, digits) : "-"; }
// p-values: 3 decimals, "<0.001" below.
std::string p_text(double p) { return p < 0.001 ? "<0.001" : fixed(p, 3); }

const std::string& condition_name(const StudyReport& r, int c) { return r.conditions[static_cast<std::size_t>(c)].name; }

std::string order_text(const StudyReport& r, const std::vector<int>& order) {
  std::string s;
  for (const int c : order) s += (s.empty() ? "" : " \u2192 ") + condition_name(r, c);
  return s;
}

std::string dist_text(const ItemConditionStats& c) {
  std::string s;
  for (const auto& [v, n] : c.distribution) s += (s.empty() ? "" : " / ") + std::to_string(n);
  return s;
}

std::size_t count_of(const ItemConditionStats& c, const std::string& value) {
  for (const auto& [v, n] : c.distribution)
    if (v == value) return n;
  return 0;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// HTML

namespace {

// The online report's look (src/online/report.cpp), plus the chart's bar styles.
const char* kPageCss = R"css(
section{background:var(--card);border:1px solid var(--line);border-radius:10px;padding:20px 24px;margin:0 0 20px;overflow-x:auto}
section h3{font-size:15px;margin:16px 0 6px}
.chart .item{font-size:12.5px;fill:#1d2530}
.chart .val{font-size:11px;fill:#5f6b7a}
th{font-size:12px;text-transform:uppercase;letter-spacing:.04em;color:var(--muted);font-weight:600;border-bottom:2px solid var(--line);white-space:nowrap}
td.text{text-align:left;max-width:460px;overflow-wrap:anywhere}
td.name{text-align:left;min-width:180px}
td.test{text-align:left;white-space:nowrap}
tr.first td{border-top:2px solid var(--line)}
.tag.miss{color:var(--red);background:#fde8dd}
.bar{display:inline-block;width:120px;height:9px;background:#edf0f5;border-radius:5px;vertical-align:middle;overflow:hidden}
.swatch{display:inline-block;width:10px;height:10px;border-radius:2px;margin-right:6px;vertical-align:baseline}
.muted{color:var(--muted)}
)css";

const char* kPalette[] = {"#9ca3af", "#2563eb", "#ea8a0b", "#15803d", "#7c3aed", "#c026d3", "#0f766e", "#c2410c"};
std::string color_of(std::size_t c) { return kPalette[c % (sizeof kPalette / sizeof *kPalette)]; }



std::string swatch(std::size_t c) {
  return "<span class=\"swatch\" style=\"background:" + color_of(c) + "\"></span>";
}

// Cut long labels for the chart (the full text is in the SVG <title>).
std::string shorten(const std::string& s, std::size_t max) {
  if (s.size() <= max) return s;
  std::size_t cut = max - 1;
  while (cut > 0 && (static_cast<unsigned char>(s[cut]) & 0xC0) == 0x80) --cut;  // not inside a UTF-8 character
  return s.substr(0, cut) + "\u2026";
}

// Horizontal grouped bars: one group per item, one bar per condition from `base` to the mean,
// whiskers at mean +- one standard error (sd / sqrt(n)).
std::string means_chart(const StudyReport& r, Scale scale) {
  std::vector<const ItemSummary*> items;
  for (const auto& it : r.items)
    if (it.item.scale == scale) items.push_back(&it);
  if (items.empty()) return "";
  const bool likert = scale == Scale::Likert5;
  const double lo = likert ? 1.0 : -1.0, hi = likert ? 5.0 : 1.0, base = likert ? 1.0 : 0.0;
  const std::size_t k = r.conditions.size();
  const double W = 1000, L = 360, R = 56, bh = 11, gap = 2, pad = 12;
  const double group = static_cast<double>(k) * (bh + gap) - gap + pad;

  // Legend rows first: they decide where the plot starts.
  std::ostringstream legend;
  double lx = L, ly = 18;
  for (std::size_t c = 0; c < k; ++c) {
    const double w = 24 + 7.4 * static_cast<double>(r.conditions[c].name.size()) + 22;
    if (lx > L && lx + w > W - R) {
      lx = L;
      ly += 20;
    }
    legend << "<rect x=\"" << fixed(lx, 1) << "\" y=\"" << fixed(ly - 6, 1) << "\" width=\"14\" height=\"11\" rx=\"2\" fill=\""
           << color_of(c) << "\"/><text x=\"" << fixed(lx + 20, 1) << "\" y=\"" << fixed(ly + 4, 1) << "\" class=\"legend\">"
           << html_escape(r.conditions[c].name) << "</text>\n";
    lx += w;
  }
  const double T = ly + 22, ph = group * static_cast<double>(items.size()), B = 44, H = T + ph + B, pw = W - L - R;
  const auto X = [&](double v) { return L + (std::clamp(v, lo, hi) - lo) / (hi - lo) * pw; };

  std::ostringstream s;
  s << "<svg class=\"chart\" viewBox=\"0 0 " << W << " " << fixed(H, 0) << "\" role=\"img\" aria-label=\"Mean answer per item and condition ("
    << (likert ? "1 to 5" : "agree 1, neutral 0, disagree -1") << ")\" xmlns=\"http://www.w3.org/2000/svg\">\n";
  s << "<rect x=\"" << L << "\" y=\"" << fixed(T, 1) << "\" width=\"" << pw << "\" height=\"" << fixed(ph, 1)
    << "\" fill=\"#fbfcfe\" stroke=\"#d9dee5\"/>\n";
  const std::vector<double> ticks = likert ? std::vector<double>{1, 2, 3, 4, 5} : std::vector<double>{-1, -0.5, 0, 0.5, 1};
  for (const double v : ticks) {
    s << "<line x1=\"" << fixed(X(v), 1) << "\" x2=\"" << fixed(X(v), 1) << "\" y1=\"" << fixed(T, 1) << "\" y2=\""
      << fixed(T + ph + 5, 1) << "\" stroke=\"" << (v == base && !likert ? "#8a94a3" : "#e6e9ef") << "\"/>";
    s << "<text x=\"" << fixed(X(v), 1) << "\" y=\"" << fixed(T + ph + 20, 1) << "\" text-anchor=\"middle\" class=\"tick\">"
      << (likert ? fixed(v, 0) : fixed(v, 1)) << "</text>\n";
  }
  for (std::size_t i = 0; i < items.size(); ++i) {
    const auto& it = *items[i];
    const double gy = T + static_cast<double>(i) * group + pad / 2;
    const std::string label = it.item.label();
    s << "<text x=\"" << L - 10 << "\" y=\"" << fixed(gy + (group - pad) / 2 + 4, 1)
      << "\" text-anchor=\"end\" class=\"item\"><title>" << html_escape(it.item.text) << "</title>"
      << html_escape(shorten(label, 46)) << "</text>\n";
    for (std::size_t c = 0; c < k; ++c) {
      const auto& st = it.conditions[c];
      if (!st.mean) continue;
      const double y = gy + static_cast<double>(c) * (bh + gap);
      const double x0 = X(base), x1 = X(*st.mean);
      s << "<rect x=\"" << fixed(std::min(x0, x1), 1) << "\" y=\"" << fixed(y, 1) << "\" width=\""
        << fixed(std::max(std::fabs(x1 - x0), 1.5), 1) << "\" height=\"" << bh << "\" fill=\"" << color_of(c)
        << "\"><title>" << html_escape(r.conditions[c].name) << ": mean " << num(st.mean) << ", sd " << num(st.sd)
        << ", n " << st.n << "</title></rect>";
      if (st.sd && st.n > 1) {
        const double se = *st.sd / std::sqrt(static_cast<double>(st.n));
        const double e0 = X(*st.mean - se), e1 = X(*st.mean + se), cy = y + bh / 2;
        s << "<path d=\"M" << fixed(e0, 1) << " " << fixed(cy, 1) << " H" << fixed(e1, 1) << " M" << fixed(e0, 1) << " "
          << fixed(cy - 4, 1) << " V" << fixed(cy + 4, 1) << " M" << fixed(e1, 1) << " " << fixed(cy - 4, 1) << " V"
          << fixed(cy + 4, 1) << "\" stroke=\"#1d2530\" stroke-width=\"1.2\" fill=\"none\"/>";
      }
      s << "<text x=\"" << fixed(L + pw + 6, 1) << "\" y=\"" << fixed(y + bh - 2, 1) << "\" class=\"val\">"
        << num(st.mean) << "</text>\n";
    }
  }
  s << "<text x=\"" << L + pw / 2 << "\" y=\"" << fixed(H - 8, 1) << "\" text-anchor=\"middle\" class=\"axis\">"
    << (likert ? "Mean (1-5), whiskers \u00b1 1 standard error" : "Mean (agree 1, neutral 0, disagree \u22121), whiskers \u00b1 1 standard error")
    << "</text>\n";
  s << legend.str() << "</svg>\n";
  return s.str();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Tables: each built once, written by both renderers

namespace {


bool has_items(const StudyReport& r, Scale scale) {
  return std::any_of(r.items.begin(), r.items.end(), [&](const auto& it) { return it.item.scale == scale; });
}
// A condition's name after its colour's swatch (HTML).
Cell condition_cell(const StudyReport& r, std::size_t c) {
  return {r.conditions[c].name, swatch(c) + html_escape(r.conditions[c].name)};
}

Table conditions_table(const StudyReport& r) {
  Table t{{{"#", kRight, "", "", In::kMarkdown},
           {"Condition", kLeft, "l", "l"},
           {"Policy", kLeft, "l", "text", In::kHtml},
           {"Adapters", kLeft, "l", "text", In::kHtml},
           {"State", kLeft, "l", "text", In::kHtml},
           {"Sessions"},
           {"Turns"},
           {"Answered"},
           {"YES"},
           {"Approval", kRight, "", "", In::kBoth, "YES %"},
           {"", kLeft, "l", "l", In::kHtml}},
          {}};
  for (std::size_t c = 0; c < r.conditions.size(); ++c) {
    const auto& cond = r.conditions[c];
    t.rows.push_back({{count_cell(c), condition_cell(r, c), {cond.policy.value_or("-")}, {cond.adapters.value_or("-")},
                       {cond.state.value_or("-")}, count_cell(cond.sessions), count_cell(cond.turns), count_cell(cond.answered),
                       count_cell(cond.approved), {pct_sign(cond.approval)}, {"", html_bar(cond.approval)}}});
  }
  return t;
}

// Markdown joins a participant's sessions in one cell; HTML gives each session position a column.
Table participants_table(const StudyReport& r) {
  const std::size_t k = r.conditions.size();
  Table t{{{"Participant", kLeft, "l", "l"},
           {"Sequence (1-based)", kRight, "", "", In::kBoth, "Sequence"},
           {"Order", kLeft, "l", "l"},
           {"Sessions", kLeft, "", "", In::kMarkdown}},
          {},
          "No participants."};
  for (std::size_t p = 1; p <= k; ++p) t.columns.push_back({"Session " + std::to_string(p), kLeft, "l", "l", In::kHtml});
  for (const auto& p : r.participants) {
    std::string sessions;
    for (const auto& s : p.sessions) {
      sessions += (sessions.empty() ? "" : "; ") + std::to_string(s.session) + ": " + s.label + " (" +
                  condition_name(r, s.condition) + ") ";
      sessions += s.present ? std::to_string(s.approved) + "/" + std::to_string(s.answered) + " YES" : "**missing**";
    }
    Row row{{{p.id}, count_cell(static_cast<std::size_t>(p.sequence + 1)), {order_text(r, p.order)}, {sessions}},
            p.complete() ? "" : "hl"};
    for (const auto& s : p.sessions) {
      std::string html = swatch(static_cast<std::size_t>(s.condition)) + html_escape(s.label) + " ";
      html += s.present ? "<span class=\"muted\">" + std::to_string(s.approved) + "/" + std::to_string(s.answered) +
                              " YES, " + std::to_string(s.answers.size()) + " answers</span>"
                        : std::string("<span class=\"tag miss\">missing</span>");
      row.cells.push_back({"", html});
    }
    t.rows.push_back(std::move(row));
  }
  return t;
}

// One scale's items, a row per condition. Markdown gives the 5-point distribution in one cell;
// HTML a column per value, the item and its tests once per item (rowspan), the SD of A/N/D items.
Table items_table(const StudyReport& r, Scale scale) {
  const std::size_t k = r.conditions.size();
  const bool likert = scale == Scale::Likert5;
  Table t{{{"Item", kLeft, "l", "name"}, {"Condition", kLeft, "l", "l"}, {"n"}}, {}};
  if (likert) {
    for (const char* h : {"Mean", "SD", "Median"}) t.columns.push_back({h});
    t.columns.push_back({"1 / 2 / 3 / 4 / 5", kLeft, "", "", In::kMarkdown});
    for (const auto& v : scale_values(scale)) t.columns.push_back({v, kRight, "", "", In::kHtml});
  } else {
    for (const char* h : {"A", "N", "D", "Mean"}) t.columns.push_back({h});
    t.columns.push_back({"SD", kRight, "", "", In::kHtml});
  }
  t.columns.push_back({"Test", kLeft, "l", "test", In::kHtml});
  for (const auto& it : r.items) {
    if (it.item.scale != scale) continue;
    std::string tests;  // HTML: the item's paired tests
    for (const auto& pt : r.tests) {
      if (pt.item != it.item.id) continue;
      const auto pair = html_escape(condition_name(r, pt.a)) + " vs " + html_escape(condition_name(r, pt.b));
      if (pt.pairs == 0) {
        tests += pair + ": no pairs<br>";
        continue;
      }
      tests += (k > 2 ? pair + ": " : "") + "p = " + html_escape(p_text(pt.result.p_value)) +
               " <span class=\"muted\">(W = " + num(pt.result.statistic, 1) + ", n = " + std::to_string(pt.pairs) +
               ")</span><br>";
    }
    const int span = static_cast<int>(k);
    for (std::size_t c = 0; c < it.conditions.size(); ++c) {
      const auto& st = it.conditions[c];
      const bool first = c == 0;
      Row row{{first ? Cell{it.item.label(),
                            html_escape(it.item.label()) + "<br><span class=\"muted\">" + html_escape(it.item.id) + "</span>", span}
                     : Cell{},
               condition_cell(r, c), count_cell(st.n)},
              first ? "first" : ""};
      const Cell mean{num(st.mean), "<b>" + num(st.mean) + "</b>"};
      if (likert) {
        row.cells.insert(row.cells.end(), {mean, {num(st.sd)}, {num(st.median, 1)}, {dist_text(st)}});
        for (const auto& v : scale_values(scale)) row.cells.push_back(count_cell(count_of(st, v)));
      } else {
        row.cells.insert(row.cells.end(), {count_cell(count_of(st, "agree")), count_cell(count_of(st, "neutral")),
                                           count_cell(count_of(st, "disagree")), mean, {num(st.sd)}});
      }
      row.cells.push_back(first ? Cell{"", tests, span} : Cell{});
      t.rows.push_back(std::move(row));
    }
  }
  return t;
}

// Rows with p < 0.05 highlighted (HTML).
Table tests_table(const StudyReport& r) {
  Table t{{{"Item", kLeft, "l", "l"},
           {"Conditions", kLeft, "l", "l", In::kBoth, "x vs y"},
           {"Pairs"},
           {"Mean x"},
           {"Mean y"},
           {"Nonzero"},
           {"W+"},
           {"W-", kRight, "", "", In::kBoth, "W\u2212"},
           {"W"},
           {"z"},
           {"p"},
           {"Method", kLeft, "l", "l"}},
          {}};
  for (const auto& pt : r.tests) {
    const auto& w = pt.result;
    Row row{{{pt.item}, {condition_name(r, pt.a) + " vs " + condition_name(r, pt.b)}, count_cell(pt.pairs), {num(pt.mean_a)},
             {num(pt.mean_b)}},
            pt.pairs > 0 && w.p_value < 0.05 ? "hl" : ""};
    if (pt.pairs == 0)
      row.cells.resize(t.columns.size(), Cell{"-"});
    else
      row.cells.insert(row.cells.end(), {count_cell(w.nonzero), {num(w.w_plus, 1)}, {num(w.w_minus, 1)}, {num(w.statistic, 1)},
                                         {num(w.z, 3)}, {p_text(w.p_value)}, {w.method}});
    t.rows.push_back(std::move(row));
  }
  return t;
}

// The mean by session position (all participants), the change from the first to the last (HTML),
// and each condition's means by position.
Table order_effects_table(const StudyReport& r) {
  const std::size_t k = r.conditions.size();
  Table t{{{"Item", kLeft, "l", "l"}}, {}};
  for (std::size_t p = 1; p <= k; ++p) t.columns.push_back({"Session " + std::to_string(p)});
  t.columns.push_back({"\u0394 last \u2212 first", kRight, "", "", In::kHtml});
  for (std::size_t c = 0; c < k; ++c)
    t.columns.push_back({r.conditions[c].name, kRight, "", "", In::kBoth,
                         swatch(c) + html_escape(r.conditions[c].name) + " by session"});
  for (const auto& oe : r.order_effects) {
    Row row{{{oe.item}}};
    for (const auto& p : oe.positions)
      row.cells.push_back({num(p.mean) + " (" + std::to_string(p.n) + ")",
                           num(p.mean) + " <span class=\"muted\">(" + std::to_string(p.n) + ")</span>"});
    std::optional<double> delta;
    if (oe.positions.front().mean && oe.positions.back().mean) delta = *oe.positions.back().mean - *oe.positions.front().mean;
    row.cells.push_back({(delta && *delta > 0 ? "+" : "") + num(delta)});
    for (const auto& by_position : oe.by_condition) {
      std::string cell;
      for (const auto& p : by_position) cell += (cell.empty() ? "" : " / ") + num(p.mean);
      row.cells.push_back({cell});
    }
    t.rows.push_back(std::move(row));
  }
  return t;
}

// All text answers (with their condition), or one condition's (HTML: a table per condition).
Table text_answers_table(const StudyReport& r, std::optional<int> only = std::nullopt) {
  Table t{{{"Participant", kLeft, "l", "l"}, {"Session"}, {"Item", kLeft, "l", "l"}, {"Answer", kLeft, "l", "text"}}, {}};
  if (!only) t.columns.insert(t.columns.begin(), {"Condition", kLeft, "l", "l"});
  for (const auto& a : r.text_answers) {
    if (only && a.condition != *only) continue;
    Row row{{{a.participant}, {std::to_string(a.session)}, {a.item}, {a.text}}};
    if (!only) row.cells.insert(row.cells.begin(), {condition_name(r, a.condition)});
    t.rows.push_back(std::move(row));
  }
  return t;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Markdown

std::string to_markdown(const StudyReport& r) {
  std::ostringstream o;
  o << "# Study report: " << r.name << "\n\n";
  if (!r.source.empty()) o << "Study: `" << r.source << "`\n\n";
  o << r.participants.size() << " participants (" << r.complete_participants << " complete), "
    << r.conditions.size() << " conditions, " << r.present_sessions << " of " << r.expected_sessions
    << " sessions.";
  if (!r.imbalance.empty()) o << " Design: " << md_cell(r.imbalance) << ".";
  o << "\n\n## Conditions\n\n" << markdown_table(conditions_table(r)) << "\n";
  o << "## Participants\n\n" << markdown_table(participants_table(r)) << "\n";
  for (const auto& [scale, title] : {std::pair{Scale::Likert5, "5-point items (1-5, higher = more positive)"},
                                     std::pair{Scale::AgreeNeutralDisagree,
                                               "Agree / Neutral / Disagree items (mean: agree 1, neutral 0, disagree -1)"}}) {
    if (has_items(r, scale)) o << "## " << title << "\n\n" << markdown_table(items_table(r, scale)) << "\n";
  }
  if (!r.tests.empty())
    o << "## Paired tests (Wilcoxon signed-rank, two-sided; x = first condition)\n\n" << markdown_table(tests_table(r)) << "\n";
  if (!r.order_effects.empty())
    o << "## Order effects (mean by session position)\n\n" << markdown_table(order_effects_table(r))
      << "\nPer condition: the mean at session 1 / 2 / ... (n in parentheses for all participants).\n\n";
  if (!r.text_answers.empty()) o << "## Text answers\n\n" << markdown_table(text_answers_table(r)) << "\n";
  return o.str();
}

std::string to_html(const StudyReport& r) {
  const std::size_t k = r.conditions.size();
  std::ostringstream h;
  h << "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
    << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
    << "<title>Study report \u2014 " << html_escape(r.name) << "</title>\n<style>" << report_base_css() << kPageCss
    << "</style>\n</head>\n<body>\n<main>\n";
  h << "<header><h1>Study report: " << html_escape(r.name) << "</h1><p class=\"sub\">"
    << (r.source.empty() ? std::string("Study") : html_escape(r.source)) << " &middot; " << r.participants.size()
    << " participant" << (r.participants.size() == 1 ? "" : "s") << " &middot; " << k << " conditions &middot; "
    << html_escape(r.questionnaire.name()) << " (" << r.questionnaire.items().size() << " items)</p></header>\n";

  // Cards.
  h << "<div class=\"cards\">\n";
  h << html_card("Participants", std::to_string(r.complete_participants) + " / " + std::to_string(r.participants.size()),
            "complete; " + std::to_string(r.present_sessions) + " of " + std::to_string(r.expected_sessions) + " sessions");
  h << html_card("Design", r.imbalance.empty() ? "balanced" : "imbalanced",
            r.imbalance.empty() ? "counterbalanced orders" : "see the participants table");
  for (std::size_t c = 0; c < k; ++c) {
    const auto& cond = r.conditions[c];
    h << html_card(swatch(c) + "Approval &middot; " + html_escape(cond.name), pct_sign(cond.approval),
              std::to_string(cond.approved) + " YES of " + std::to_string(cond.answered) + " answered, " +
                  std::to_string(cond.sessions) + " session" + (cond.sessions == 1 ? "" : "s"));
  }
  h << "</div>\n";

  // Conditions.
  h << "<section><h2>Conditions</h2><p class=\"note\">Approval from the session files: approved / answered turns. "
       "Participants saw only the blind labels (robot A, robot B, ...), by session order.</p>\n"
    << html_table(conditions_table(r)) << "</section>\n";

  // Charts.
  for (const Scale scale : {Scale::Likert5, Scale::AgreeNeutralDisagree}) {
    const std::string chart = means_chart(r, scale);
    if (chart.empty()) continue;
    h << "<section><h2>" << (scale == Scale::Likert5 ? "5-point items: mean per condition" : "Agree / Neutral / Disagree items: mean per condition")
      << "</h2><p class=\"note\">"
      << (scale == Scale::Likert5 ? "1 = the left anchor, 5 = the right anchor (higher = more positive). "
                                  : "Agree counts 1, neutral 0, disagree \u22121. ")
      << "Whiskers: \u00b1 one standard error (sd / \u221an).</p>\n"
      << chart << "</section>\n";
  }

  // Item tables.
  for (const Scale scale : {Scale::Likert5, Scale::AgreeNeutralDisagree}) {
    if (!has_items(r, scale)) continue;
    const bool likert = scale == Scale::Likert5;
    h << "<section><h2>" << (likert ? "5-point items" : "Agree / Neutral / Disagree items") << "</h2><p class=\"note\">"
      << (likert ? "Counts of answers 1 to 5; sd is the sample standard deviation."
                 : "Counts of Agree / Neutral / Disagree; the mean takes them as 1 / 0 / \u22121.")
      << " p: two-sided Wilcoxon signed-rank test over participants who answered under both conditions.</p>\n"
      << html_table(items_table(r, scale)) << "</section>\n";
  }

  // Paired tests.
  if (!r.tests.empty()) {
    h << "<section><h2>Paired tests</h2><p class=\"note\">Wilcoxon signed-rank, two-sided, on x \u2212 y with x the "
         "first condition of the pair (study.json's order). Zero differences by Pratt's method, ties by midranks; exact "
         "p-value up to 20 nonzero differences, else the normal approximation without continuity correction. "
         "Rows with p &lt; 0.05 highlighted.</p>\n"
      << html_table(tests_table(r)) << "</section>\n";
  }

  // Order effects.
  if (!r.order_effects.empty()) {
    h << "<section><h2>Order effects</h2><p class=\"note\">Mean answer by the session's position, over all participants "
         "(n in parentheses), and per condition at each position. The paper saw participants favour their second "
         "session.</p>\n"
      << html_table(order_effects_table(r)) << "</section>\n";
  }

  // Participants.
  h << "<section><h2>Participants</h2><p class=\"note\">Sequence: the row of the Williams design (1-based). "
    << (r.imbalance.empty() ? std::string("The design is balanced.") : "Imbalance: " + html_escape(r.imbalance))
    << "</p>\n" << html_table(participants_table(r)) << "</section>\n";

  // Text answers.
  h << "<section><h2>Text answers</h2><p class=\"note\">Open questions, by condition.</p>\n";
  if (r.text_answers.empty()) h << "<p class=\"empty\">No text answers.</p>\n";
  for (std::size_t c = 0; c < k; ++c) {
    bool any = false;
    for (const auto& a : r.text_answers) any |= a.condition == static_cast<int>(c);
    if (!any) continue;
    h << "<h3>" << swatch(c) << html_escape(r.conditions[c].name) << "</h3>\n"
      << html_table(text_answers_table(r, static_cast<int>(c))) << "\n";
  }
  h << "</section>\n";

  h << "<footer>grpo report &middot; study " << html_escape(r.name) << " &middot; " << r.present_sessions << " of "
    << r.expected_sessions << " sessions</footer>\n</main>\n</body>\n</html>\n";
  return h.str();
}

}  // namespace grpo::study
