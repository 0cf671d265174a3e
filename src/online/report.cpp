#include "grpo/online/report.hpp"

#include "grpo/data/percentiles.hpp"
#include "grpo/online/log_records.hpp"

#include "detail/report_css.hpp"
#include "detail/report_format.hpp"
#include "detail/report_table.hpp"
#include "io/file_util.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace grpo::online {
namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

// Errors about a record, in the log records' own form: "WHERE (TYPE): ...".
[[noreturn]] void fail_at(const std::string& where, const char* type, const std::string& what) {
  throw std::runtime_error(where + " (" + type + "): " + what);
}

struct TutorMark {
  bool truth = false;
  std::string answer;  // yes, no, silent
};

struct TurnRow {
  std::size_t record = 0;  // index of the turn record
  std::int64_t session = 0;
  std::string id;
  std::string emotion;
  double latency_ms = 0.0;
  std::string human;
  std::optional<std::string> robot;
  bool truncated = false;
  std::optional<bool> approved;
  std::size_t feedback_record = 0;  // index + 1 of the feedback record (0: none)
  std::optional<TutorMark> tutor;
  std::size_t tutor_record = 0;
};

struct Attachment {  // a feedback or tutor record, attached to its turn after all turns are known
  std::size_t index;
  std::int64_t session;
  std::string id;
  std::string where;
  bool approved = false;
  std::optional<std::string> emotion;
  TutorMark tutor;
};

std::optional<double> ratio(std::size_t num, std::size_t den) {
  if (den == 0) return std::nullopt;
  return static_cast<double>(num) / static_cast<double>(den);
}

LatencyStats latency_stats(std::vector<double> v) {
  LatencyStats s;
  s.count = v.size();
  if (v.empty()) return s;
  const auto at = data::percentiles(v, {50, 90, 99, 100});
  s.p50 = at[0];
  s.p90 = at[1];
  s.p99 = at[2];
  s.max = at[3];
  return s;
}

void check_options(const ReportOptions& o) {
  if (o.bin_size < 1)
    throw std::invalid_argument("report options: bin_size must be at least 1, got " + std::to_string(o.bin_size));
  if (o.window < 1)
    throw std::invalid_argument("report options: window must be at least 1, got " + std::to_string(o.window));
  if (!(o.target >= 0.0 && o.target <= 1.0))
    throw std::invalid_argument("report options: target must be in [0, 1], got " + std::to_string(o.target));
  if (o.rejected_examples < 0)
    throw std::invalid_argument("report options: rejected_examples must be at least 0, got " +
                                std::to_string(o.rejected_examples));
}

std::string turn_name(std::int64_t session, const std::string& id) {
  return "turn '" + id + "' of session " + std::to_string(session);
}

Report compute(const std::vector<json>& records, const ReportOptions& options,
               const std::function<std::string(std::size_t)>& where_of) {
  check_options(options);
  Report rep;
  rep.options = options;

  std::vector<TurnRow> turns;
  std::map<std::pair<std::int64_t, std::string>, std::size_t> turn_at;  // (session, id) -> turns index
  std::vector<Attachment> feedbacks, tutors;
  std::vector<std::int64_t> session_order;
  std::set<std::int64_t> seen_sessions;
  std::vector<double> update_ms;
  bool has_gradient_counts = false;

  for (std::size_t i = 0; i < records.size(); ++i) {
    const auto record = parse_log_record(records[i], where_of(i));
    if (!record) continue;  // records of other tools
    const std::int64_t session = std::visit([](const auto& r) { return r.session; }, *record);
    if (seen_sessions.insert(session).second) session_order.push_back(session);

    if (const auto* r = std::get_if<TurnRecord>(&*record)) {
      TurnRow t;
      t.session = session;
      t.id = r->id;
      t.emotion = r->emotion;
      t.latency_ms = r->latency_ms;
      t.human = r->human;
      t.robot = r->robot;
      t.truncated = r->truncated;
      t.record = i;
      const auto key = std::make_pair(session, t.id);
      if (const auto it = turn_at.find(key); it != turn_at.end())
        fail_at(where_of(i), "turn", "a second record for " + turn_name(session, t.id) + " (first: " +
                                         where_of(turns[it->second].record) + ")");
      turn_at.emplace(key, turns.size());
      turns.push_back(std::move(t));
    } else if (const auto* r = std::get_if<FeedbackRecord>(&*record)) {
      Attachment a;
      a.index = i;
      a.session = session;
      a.id = r->id;
      a.where = where_of(i);
      a.approved = r->approved;
      a.emotion = r->emotion;
      feedbacks.push_back(std::move(a));
    } else if (const auto* r = std::get_if<TutorRecord>(&*record)) {
      Attachment a;
      a.index = i;
      a.session = session;
      a.id = r->id;
      a.where = where_of(i);
      a.tutor.truth = r->truth;
      a.tutor.answer = r->answer;
      tutors.push_back(std::move(a));
    } else if (const auto* r = std::get_if<QuestionnaireRecord>(&*record)) {
      QuestionnaireRound q;
      q.interaction = turns.size();
      q.session = session;
      q.name = r->name;
      q.answers = r->answers;
      rep.questionnaires.push_back(std::move(q));
    } else if (const auto* r = std::get_if<UpdateRecord>(&*record)) {
      if (r->discarded) {
        DiscardedUpdate d;
        d.session = session;
        d.step = r->step;
        d.reason = r->reason;
        rep.updates.discarded_steps.push_back(std::move(d));
        continue;
      }
      UpdatePoint u;
      u.session = session;
      u.step = r->step;
      u.kl = r->kl;
      u.kl_max = r->kl_max;
      u.loss = r->loss;
      u.clip_frac = r->clip_frac;
      u.entropy = r->entropy;
      u.ms = r->ms;
      u.batch = r->batch;
      u.replayed = r->replayed;
      if (r->gradient_turns) {
        u.gradient_turns = *r->gradient_turns;
        has_gradient_counts = true;
      }
      update_ms.push_back(u.ms);
      rep.updates.steps.push_back(u);
    }
  }

  // Answers and tutor records name their turn; the turn may come anywhere in the log.
  for (const auto& a : feedbacks) {
    const auto it = turn_at.find({a.session, a.id});
    const auto fail = [&a](const std::string& what) { fail_at(a.where, "feedback", what); };
    if (it == turn_at.end()) fail("no " + turn_name(a.session, a.id) + " in the log");
    auto& t = turns[it->second];
    if (t.feedback_record)
      fail(turn_name(a.session, a.id) + " already has feedback (" + where_of(t.feedback_record - 1) + ")");
    if (a.emotion && *a.emotion != t.emotion)
      fail("emotion \"" + *a.emotion + "\" is not the one " + turn_name(a.session, a.id) + " showed (\"" +
           t.emotion + "\")");
    t.approved = a.approved;
    t.feedback_record = a.index + 1;
  }
  for (const auto& a : tutors) {
    const auto it = turn_at.find({a.session, a.id});
    const auto fail = [&a](const std::string& what) { fail_at(a.where, "tutor", what); };
    if (it == turn_at.end()) fail("no " + turn_name(a.session, a.id) + " in the log");
    auto& t = turns[it->second];
    if (t.tutor_record)
      fail(turn_name(a.session, a.id) + " already has a tutor record (" + where_of(t.tutor_record - 1) + ")");
    t.tutor = a.tutor;
    t.tutor_record = a.index + 1;
  }

  // Totals, cumulative and rolling approval.
  const std::size_t n = turns.size();
  const auto window = static_cast<std::size_t>(options.window);
  auto& tot = rep.totals;
  tot.interactions = n;
  tot.sessions = session_order.size();
  std::vector<std::size_t> approved_prefix = {0};  // approvals among the first k answers
  rep.cumulative.reserve(n);
  rep.rolling.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& t = turns[i];
    if (i == 0 || t.session != turns[i - 1].session) rep.session_starts.push_back({i + 1, t.session});
    tot.truncated += t.truncated;
    if (t.approved) {
      tot.answered++;
      tot.approved += *t.approved;
      approved_prefix.push_back(approved_prefix.back() + (*t.approved ? 1 : 0));
    } else {
      tot.silent++;
    }
    rep.cumulative.push_back(ratio(tot.approved, tot.answered));
    const std::size_t a = tot.answered;
    if (a >= window)
      rep.rolling.push_back(ratio(approved_prefix[a] - approved_prefix[a - window], window));
    else
      rep.rolling.push_back(std::nullopt);
  }
  tot.approval = ratio(tot.approved, tot.answered);

  // Where the rolling approval reaches the target, and from where it stays there. A tiny tolerance
  // so that 27/30 counts as 90%.
  const auto at_target = [&](const std::optional<double>& v) { return v && *v >= options.target - 1e-12; };
  for (std::size_t i = 0; i < n; ++i)
    if (at_target(rep.rolling[i])) {
      rep.target.reached_at = i + 1;
      break;
    }
  for (std::size_t i = n; i > 0 && at_target(rep.rolling[i - 1]); --i) rep.target.stays_above_from = i;

  // Bins.
  const auto bin = static_cast<std::size_t>(options.bin_size);
  for (std::size_t start = 0; start < n; start += bin) {
    ApprovalBin b;
    b.first = start + 1;
    b.last = std::min(start + bin, n);
    for (std::size_t i = start; i < b.last; ++i) {
      const auto& t = turns[i];
      if (t.approved) {
        b.answered++;
        b.approved += *t.approved;
      }
      if (t.tutor) {
        b.tutor_turns++;
        b.truthful += t.tutor->truth;
      }
    }
    b.approval = ratio(b.approved, b.answered);
    b.true_approval = ratio(b.truthful, b.tutor_turns);
    rep.bins.push_back(b);
  }

  // Sessions, in order of first appearance.
  std::map<std::int64_t, SessionApproval> by_session;
  for (const auto s : session_order) by_session[s].session = s;
  for (const auto& t : turns) {
    auto& s = by_session[t.session];
    s.turns++;
    if (t.approved) {
      s.answered++;
      s.approved += *t.approved;
    }
  }
  for (const auto s : session_order) {
    auto& sa = by_session[s];
    sa.approval = ratio(sa.approved, sa.answered);
    rep.sessions.push_back(sa);
    if (sa.answered > 0) {
      if (!rep.first_session) rep.first_session = sa;
      rep.last_session = sa;
    }
  }

  // Emotions: most shown first, ties by name.
  std::map<std::string, EmotionApproval> by_emotion;
  for (const auto& t : turns) {
    auto& e = by_emotion[t.emotion];
    e.emotion = t.emotion;
    e.shown++;
    if (t.approved) {
      e.answered++;
      e.approved += *t.approved;
    }
  }
  for (auto& [name, e] : by_emotion) {
    e.approval = ratio(e.approved, e.answered);
    rep.emotions.push_back(e);
  }
  std::stable_sort(rep.emotions.begin(), rep.emotions.end(),
                   [](const EmotionApproval& a, const EmotionApproval& b) { return a.shown > b.shown; });

  // Updates.
  auto& up = rep.updates;
  up.count = up.steps.size();
  up.discarded = up.discarded_steps.size();
  if (up.count > 0) {
    double kl = 0, loss = 0, clip = 0, entropy = 0;
    double max_kl = up.steps.front().kl, max_kl_max = up.steps.front().kl_max;
    for (const auto& u : up.steps) {
      kl += u.kl;
      loss += u.loss;
      clip += u.clip_frac;
      entropy += u.entropy;
      max_kl = std::max(max_kl, u.kl);
      max_kl_max = std::max(max_kl_max, u.kl_max);
    }
    const auto c = static_cast<double>(up.count);
    up.mean_kl = kl / c;
    up.mean_loss = loss / c;
    up.mean_clip_frac = clip / c;
    up.mean_entropy = entropy / c;
    up.max_kl = max_kl;
    up.max_kl_max = max_kl_max;
    if (has_gradient_counts) {
      up.new_turns = up.replayed_turns = up.gradient_turns = 0;
      for (const auto& u : up.steps) {
        *up.new_turns += u.batch;
        *up.replayed_turns += u.replayed;
        *up.gradient_turns += u.gradient_turns;
      }
    }
  }

  // Latency.
  std::vector<double> decision_ms;
  decision_ms.reserve(n);
  for (const auto& t : turns) decision_ms.push_back(t.latency_ms);
  rep.decision_latency = latency_stats(std::move(decision_ms));
  rep.update_latency = latency_stats(std::move(update_ms));

  // The tutor's truth.
  if (!tutors.empty()) {
    TutorSummary ts;
    for (const auto& t : turns) {
      if (!t.tutor) continue;
      ts.records++;
      ts.truthful += t.tutor->truth;
      if (t.tutor->answer == "silent") {
        ts.silent++;
      } else {
        ts.answered++;
        ts.flipped += (t.tutor->answer == "yes") != t.tutor->truth;
      }
    }
    ts.true_approval = ratio(ts.truthful, ts.records);
    ts.flip_rate = ratio(ts.flipped, ts.answered);
    ts.silence_rate = ratio(ts.silent, ts.records);
    rep.tutor = ts;
  }

  // The last rejected turns, oldest first.
  const auto keep = static_cast<std::size_t>(options.rejected_examples);
  for (std::size_t i = n; i > 0 && rep.rejected.size() < keep; --i) {
    const auto& t = turns[i - 1];
    if (t.approved && !*t.approved) rep.rejected.push_back({i, t.session, t.id, t.emotion, t.human, t.robot});
  }
  std::reverse(rep.rejected.begin(), rep.rejected.end());
  return rep;
}

}  // namespace

Report compute_report(const std::vector<nlohmann::json>& records, const ReportOptions& options) {
  return compute(records, options, [](std::size_t i) { return "record " + std::to_string(i + 1); });
}

Report load_report(const std::string& path, const ReportOptions& options) {
  check_options(options);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw std::runtime_error("cannot read the log " + path + ": " +
                             (std::filesystem::exists(path, ec) ? "not a regular file" : "no such file"));
  const std::string text = io::read_text_file(path);
  // Same rules as read_log(): blank lines skipped, a torn last line (no '\n', or not an object)
  // ignored, any other malformed line an error.
  std::vector<json> records;
  std::vector<std::size_t> lines;
  std::size_t pos = 0, line = 0;
  while (pos < text.size()) {
    ++line;
    const std::size_t nl = text.find('\n', pos);
    const bool complete = nl != std::string::npos;
    const std::string body = text.substr(pos, complete ? nl - pos : std::string::npos);
    pos = complete ? nl + 1 : text.size();
    if (body.find_first_not_of(" \t\r") == std::string::npos) continue;
    json j = json::parse(body, nullptr, false);
    const bool is_last = pos >= text.size();
    if (j.is_discarded() || !j.is_object()) {
      if (is_last) break;
      throw std::runtime_error(path + ":" + std::to_string(line) + ": not a JSON object");
    }
    if (!complete) break;
    records.push_back(std::move(j));
    lines.push_back(line);
  }
  Report r = compute(records, options, [&](std::size_t i) { return path + ":" + std::to_string(lines[i]); });
  r.source = path;
  return r;
}

// ---------------------------------------------------------------------------------------------
// JSON

namespace {

ojson opt(const std::optional<double>& v) { return v ? ojson(*v) : ojson(nullptr); }
ojson opt(const std::optional<std::size_t>& v) { return v ? ojson(*v) : ojson(nullptr); }
ojson opt(const std::optional<std::int64_t>& v) { return v ? ojson(*v) : ojson(nullptr); }

ojson session_json(const SessionApproval& s) {
  return {{"session", s.session}, {"turns", s.turns}, {"answered", s.answered}, {"approved", s.approved},
          {"approval", opt(s.approval)}};
}

ojson latency_json(const LatencyStats& s) {
  return {{"count", s.count}, {"p50", opt(s.p50)}, {"p90", opt(s.p90)}, {"p99", opt(s.p99)}, {"max", opt(s.max)}};
}

ojson series_json(const std::vector<std::optional<double>>& v) {
  ojson a = ojson::array();
  for (const auto& x : v) a.push_back(opt(x));
  return a;
}

}  // namespace

std::string to_json(const Report& r) {
  ojson j;
  j["version"] = 1;
  j["source"] = r.source;
  j["options"] = {{"bin_size", r.options.bin_size}, {"window", r.options.window}, {"target", r.options.target}};
  const auto& t = r.totals;
  j["totals"] = {{"interactions", t.interactions}, {"answered", t.answered},   {"approved", t.approved},
                 {"rejected", t.answered - t.approved}, {"silent", t.silent}, {"approval", opt(t.approval)},
                 {"sessions", t.sessions},           {"truncated", t.truncated}};
  j["bins"] = ojson::array();
  for (const auto& b : r.bins)
    j["bins"].push_back({{"first", b.first},
                         {"last", b.last},
                         {"turns", b.turns()},
                         {"answered", b.answered},
                         {"approved", b.approved},
                         {"silent", b.turns() - b.answered},
                         {"approval", opt(b.approval)},
                         {"tutor_turns", b.tutor_turns},
                         {"true_approval", opt(b.true_approval)}});
  j["cumulative"] = series_json(r.cumulative);
  j["rolling"] = series_json(r.rolling);
  j["target"] = {{"value", r.options.target},
                 {"window", r.options.window},
                 {"reached_at", opt(r.target.reached_at)},
                 {"stays_above_from", opt(r.target.stays_above_from)}};
  j["sessions"] = ojson::array();
  for (const auto& s : r.sessions) j["sessions"].push_back(session_json(s));
  j["first_session"] = r.first_session ? session_json(*r.first_session) : ojson(nullptr);
  j["last_session"] = r.last_session ? session_json(*r.last_session) : ojson(nullptr);
  j["emotions"] = ojson::array();
  for (const auto& e : r.emotions)
    j["emotions"].push_back({{"emotion", e.emotion},
                             {"shown", e.shown},
                             {"answered", e.answered},
                             {"approved", e.approved},
                             {"approval", opt(e.approval)}});
  const auto& u = r.updates;
  ojson updates = {{"count", u.count},
                   {"discarded", u.discarded},
                   {"mean_kl", opt(u.mean_kl)},
                   {"max_kl", opt(u.max_kl)},
                   {"max_kl_max", opt(u.max_kl_max)},
                   {"mean_loss", opt(u.mean_loss)},
                   {"mean_clip_frac", opt(u.mean_clip_frac)},
                   {"mean_entropy", opt(u.mean_entropy)},
                   {"new_turns", opt(u.new_turns)},
                   {"replayed_turns", opt(u.replayed_turns)},
                   {"gradient_turns", opt(u.gradient_turns)}};
  updates["steps"] = ojson::array();
  for (const auto& s : u.steps)
    updates["steps"].push_back({{"session", s.session},
                                {"step", s.step},
                                {"kl", s.kl},
                                {"kl_max", s.kl_max},
                                {"loss", s.loss},
                                {"clip_frac", s.clip_frac},
                                {"entropy", s.entropy},
                                {"ms", s.ms}});
  updates["discarded_steps"] = ojson::array();
  for (const auto& d : u.discarded_steps)
    updates["discarded_steps"].push_back({{"session", d.session}, {"step", d.step}, {"reason", d.reason}});
  j["updates"] = std::move(updates);
  j["latency"] = {{"decision_ms", latency_json(r.decision_latency)}, {"update_ms", latency_json(r.update_latency)}};
  if (r.tutor) {
    const auto& ts = *r.tutor;
    j["tutor"] = {{"records", ts.records},
                  {"truthful", ts.truthful},
                  {"true_approval", opt(ts.true_approval)},
                  {"answered", ts.answered},
                  {"flipped", ts.flipped},
                  {"flip_rate", opt(ts.flip_rate)},
                  {"silent", ts.silent},
                  {"silence_rate", opt(ts.silence_rate)}};
  } else {
    j["tutor"] = nullptr;
  }
  j["rejected_turns"] = ojson::array();
  for (const auto& q : r.rejected)
    j["rejected_turns"].push_back({{"interaction", q.interaction},
                                   {"session", q.session},
                                   {"id", q.id},
                                   {"emotion", q.emotion},
                                   {"human", q.human},
                                   {"robot", q.robot ? ojson(*q.robot) : ojson(nullptr)}});
  j["questionnaires"] = ojson::array();
  for (const auto& q : r.questionnaires)
    j["questionnaires"].push_back({{"interaction", q.interaction}, {"session", q.session}, {"name", q.name},
                                   {"answers", ojson::parse(q.answers.dump())}});
  // Log text that is not valid UTF-8 is written with U+FFFD, as the log itself does.
  return j.dump(2, ' ', false, ojson::error_handler_t::replace) + "\n";
}

// ---------------------------------------------------------------------------------------------
// Shared formatting

namespace {

using namespace grpo::detail;  // the reports' formatting (report_format.hpp) and tables (report_table.hpp)

// "74.0" (no % sign) or "-".
std::string pct(const std::optional<double>& v, int digits = 1) { return v ? fixed(*v * 100.0, digits) : "-"; }
std::string num(const std::optional<double>& v, int digits = 3) { return v ? fixed(*v, digits) : "-"; }

// "; 120 of 160 turns carried a gradient (40 new, 120 replayed)", or "" when the log has no counts.
std::string gradient_line(const UpdateSummary& u) {
  if (!u.gradient_turns) return "";
  const auto all = *u.new_turns + *u.replayed_turns;
  std::string s = "; " + std::to_string(*u.gradient_turns) + " of " + std::to_string(all) +
                  " trained turns carried a gradient (" + std::to_string(*u.new_turns) + " new";
  if (*u.replayed_turns > 0)
    s += ", " + std::to_string(*u.replayed_turns) + " replayed: " +
         fixed(static_cast<double>(*u.replayed_turns) / static_cast<double>(u.count), 1) + " per update";
  return s + ")";
}

std::string range_text(std::size_t first, std::size_t last) {
  return std::to_string(first) + "\u2013" + std::to_string(last);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Tables: each built once, written by both renderers

namespace {


// Escaped text that may wrap after a slash ("Confusion/Sorrow/Boredom") when the column is narrow.
std::string breakable(const std::string& escaped) {
  std::string out;
  for (const char c : escaped) {
    out += c;
    if (c == '/') out += "<wbr>";
  }
  return out;
}


// Every item id answered in some round, in first-seen order.
std::vector<std::string> questionnaire_keys(const Report& r) {
  std::vector<std::string> keys;
  for (const auto& q : r.questionnaires)
    for (const auto& item : q.answers.items())
      if (std::find(keys.begin(), keys.end(), item.key()) == keys.end()) keys.push_back(item.key());
  return keys;
}

std::string answer_text(const json& answers, const std::string& key) {
  if (!answers.contains(key)) return "";
  const auto& v = answers.at(key);
  return v.is_string() ? v.get<std::string>() : v.dump();
}

// A share with its bar beside it (HTML only).
Column bar_column() { return {"", kLeft, "l", "l", In::kHtml}; }
Cell bar_cell(const std::optional<double>& v, bool truth = false) { return {"", html_bar(v, truth)}; }

// The totals line (Markdown; the HTML shows them as cards).
Table totals_table(const Report& r) {
  const auto& t = r.totals;
  Table tab{{{"Interactions"}, {"Answered"}, {"YES"}, {"NO"}, {"Silent"}, {"Approval"}, {"Sessions"}}, {}};
  tab.rows.push_back({{count_cell(t.interactions), count_cell(t.answered), count_cell(t.approved), count_cell(t.answered - t.approved),
                       count_cell(t.silent), {pct_sign(t.approval)}, count_cell(t.sessions)}});
  return tab;
}

Table bins_table(const Report& r) {
  const auto& t = r.totals;
  Table tab{{{"Interactions", kLeft, "l", "l"}, {"n"}, {"YES"}, {"NO"}, {"Silent"}, {"YES %"}, bar_column()}, {}};
  if (r.tutor) {
    tab.columns.push_back({"True %"});
    tab.columns.push_back(bar_column());
  }
  const auto row = [&](Cell first, std::size_t answered, std::size_t approved, std::size_t silent,
                       const std::optional<double>& approval, const std::optional<double>& truth) {
    Row out{{std::move(first), count_cell(answered), count_cell(approved), count_cell(answered - approved), count_cell(silent), {pct(approval)},
             bar_cell(approval)}};
    if (r.tutor) {
      out.cells.push_back({pct(truth)});
      out.cells.push_back(bar_cell(truth, true));
    }
    return out;
  };
  for (const auto& b : r.bins)
    tab.rows.push_back(row({range_text(b.first, b.last)}, b.answered, b.approved, b.turns() - b.answered, b.approval,
                           b.true_approval));
  tab.rows.push_back(row({"Total"}, t.answered, t.approved, t.silent, t.approval,
                         r.tutor ? r.tutor->true_approval : std::optional<double>()));
  tab.rows.back().html_class = "total";
  return tab;
}

// The first and last session with an answer highlighted (HTML).
Table sessions_table(const Report& r) {
  Table tab{{{"Session", kRight, "l", "l"}, {"Turns"}, {"Answered"}, {"YES"}, {"YES %"}}, {}};
  for (const auto& s : r.sessions) {
    const bool first = r.first_session && r.first_session->session == s.session;
    const bool last = r.last_session && r.last_session->session == s.session;
    const auto n = std::to_string(s.session);
    Cell name{n, n + (first ? "<span class=\"tag\">first</span>" : "") + (last ? "<span class=\"tag\">last</span>" : "")};
    tab.rows.push_back({{name, count_cell(s.turns), count_cell(s.answered), count_cell(s.approved), {pct(s.approval)}},
                        first || last ? "hl" : ""});
  }
  return tab;
}

Table emotions_table(const Report& r) {
  Table tab{{{"Emotion", kLeft, "l", "name"}, {"Shown"}, {"Answered"}, {"YES"}, {"YES %"}, bar_column()}, {}, "No turns."};
  for (const auto& e : r.emotions)
    tab.rows.push_back({{{e.emotion, breakable(html_escape(e.emotion))}, count_cell(e.shown), count_cell(e.answered),
                         count_cell(e.approved), {pct(e.approval)}, bar_cell(e.approval)}});
  return tab;
}

Table latency_table(const Report& r) {
  Table tab{{{"", kLeft, "l", "l"}, {"n"}, {"p50"}, {"p90"}, {"p99"}, {"max"}}, {}};
  const std::pair<const char*, const LatencyStats*> latencies[] = {{"Decision", &r.decision_latency},
                                                                   {"Update", &r.update_latency}};
  for (const auto& [name, s] : latencies)
    tab.rows.push_back({{{name}, count_cell(s->count), {num(s->p50, 1)}, {num(s->p90, 1)}, {num(s->p99, 1)}, {num(s->max, 1)}}});
  return tab;
}

// Updates discarded (HTML; Markdown lists them).
Table discarded_table(const Report& r) {
  Table tab{{{"Discarded in session", kLeft, "l", "l"}, {"Reason", kLeft, "l", "text"}}, {}};
  for (const auto& d : r.updates.discarded_steps) tab.rows.push_back({{{std::to_string(d.session)}, {d.reason}}});
  return tab;
}

Table rejected_table(const Report& r) {
  Table tab{{{"#"}, {"Session"}, {"Emotion", kLeft, "l", "l", In::kBoth, "Shown"}, {"Human", kLeft, "l", "text"},
             {"Robot", kLeft, "l", "text"}},
            {}};
  for (const auto& q : r.rejected)
    tab.rows.push_back({{count_cell(q.interaction), {std::to_string(q.session)}, {q.emotion}, {q.human}, {q.robot.value_or("")}}});
  return tab;
}

Table questionnaire_table(const Report& r) {
  Table tab{{{"after turn", kRight, "", "", In::kBoth, "After turn"},
             {"session", kRight, "", "", In::kBoth, "Session"}},
            {}};
  const auto keys = questionnaire_keys(r);
  for (const auto& k : keys) tab.columns.push_back({k, kLeft, "l", "text"});
  for (const auto& q : r.questionnaires) {
    Row row{{count_cell(q.interaction), {std::to_string(q.session)}}};
    for (const auto& k : keys) row.cells.push_back({answer_text(q.answers, k)});
    tab.rows.push_back(std::move(row));
  }
  return tab;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Markdown

std::string to_markdown(const Report& r) {
  std::ostringstream o;
  const auto& t = r.totals;
  const auto w = std::to_string(r.options.window);
  const auto target = fixed(r.options.target * 100.0, 0) + "%";
  o << "# Online session report\n\n";
  if (!r.source.empty()) o << "Log: `" << r.source << "`\n\n";
  o << markdown_table(totals_table(r)) << "\n";

  o << "## Approval in bins of " << r.options.bin_size << " interactions\n\n" << markdown_table(bins_table(r)) << "\n";

  o << "## Rolling approval (last " << w << " answers)\n\n";
  if (r.target.reached_at) {
    o << "Reaches " << target << " at interaction " << *r.target.reached_at << "; ";
    if (r.target.stays_above_from)
      o << "stays at or above it from interaction " << *r.target.stays_above_from << " on.\n\n";
    else
      o << "ends below it.\n\n";
  } else if (t.answered < static_cast<std::size_t>(r.options.window)) {
    o << "Fewer than " << w << " answers: no full window.\n\n";
  } else {
    o << "Never reaches " << target << ".\n\n";
  }
  if (!r.rolling.empty() && r.rolling.back())
    o << "Last rolling approval: " << pct_sign(r.rolling.back()) << "; cumulative: " << pct_sign(r.cumulative.back())
      << ".\n\n";

  o << "## Sessions\n\n";
  if (r.first_session && r.last_session)
    o << "First session (" << r.first_session->session << "): " << pct_sign(r.first_session->approval)
      << "; last session (" << r.last_session->session << "): " << pct_sign(r.last_session->approval) << ".\n\n";
  o << markdown_table(sessions_table(r)) << "\n";

  o << "## Per emotion\n\n" << markdown_table(emotions_table(r)) << "\n";

  const auto& u = r.updates;
  o << "## Updates\n\n";
  if (u.count == 0) {
    o << "No applied updates";
  } else {
    o << u.count << " updates: mean KL " << num(u.mean_kl) << ", max " << num(u.max_kl) << " (largest per-turn "
      << num(u.max_kl_max) << "), mean loss " << num(u.mean_loss) << ", mean clip fraction " << num(u.mean_clip_frac)
      << ", mean entropy " << num(u.mean_entropy) << gradient_line(u);
  }
  o << "; " << u.discarded << " discarded.\n\n";
  for (const auto& d : u.discarded_steps)
    o << "- discarded in session " << d.session << ": " << md_cell(d.reason) << "\n";
  if (!u.discarded_steps.empty()) o << "\n";

  o << "## Latency (ms)\n\n" << markdown_table(latency_table(r)) << "\n";

  if (r.tutor) {
    const auto& ts = *r.tutor;
    o << "## Simulated tutor\n\n"
      << "True approval (the shown emotion was in the tutor's accepted set): " << pct_sign(ts.true_approval) << " of "
      << ts.records << " turns; flip rate " << pct_sign(ts.flip_rate) << " (" << ts.flipped << " of " << ts.answered
      << " answers); silence rate " << pct_sign(ts.silence_rate) << " (" << ts.silent << ").\n\n";
  }

  if (!r.rejected.empty()) o << "## Last rejected turns\n\n" << markdown_table(rejected_table(r)) << "\n";
  if (!r.questionnaires.empty()) o << "## Questionnaires over time\n\n" << markdown_table(questionnaire_table(r)) << "\n";
  return o.str();
}

// ---------------------------------------------------------------------------------------------
// HTML

namespace {

// One line of a chart: points (x, y), broken where y is missing.
struct Series {
  std::string name;
  std::string color;
  std::string dash;  // SVG stroke-dasharray, empty for a solid line
  double width = 2.0;
  bool markers = false;
  std::vector<std::pair<double, std::optional<double>>> points;
};

struct Guide {  // a horizontal reference line
  double y = 0.0;
  std::string name;
  std::string color;
  std::string dash = "6 4";
};

struct Chart {
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;
  std::string x_label, y_label;
  bool y_percent = false;
  bool x_integer = true;
  std::vector<Series> series;
  std::vector<Guide> guides;
  std::vector<std::pair<double, std::string>> marks;  // vertical separators with a small label
  std::string title;                                  // for screen readers
};

// Ticks at 1, 2 or 5 times a power of ten, about `count` of them.
std::vector<double> nice_ticks(double lo, double hi, int count, bool integer) {
  if (!(hi > lo)) hi = lo + 1;
  const double raw = (hi - lo) / count;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (const double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  if (integer) step = std::max(1.0, std::round(step));
  std::vector<double> ticks;
  const double first = std::ceil(lo / step - 1e-9);
  for (int k = 0; k < 1000; ++k) {
    const double v = (first + k) * step;
    if (v > hi + step * 1e-9) break;
    ticks.push_back(v);
  }
  return ticks;
}

std::string tick_label(double v, double step, bool percent) {
  if (percent) return fixed(v * 100.0, step * 100.0 < 1 ? 1 : 0) + "%";
  int digits = 0;
  if (step < 1) digits = static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  if (std::fabs(v) < 1e-12) v = 0.0;
  return fixed(v, std::min(digits, 4));
}

std::string svg_chart(const Chart& c) {
  // The legend comes first: its rows (wrapped at the chart's width) decide where the plot starts.
  const double W = 1000, L = 64, R = 20, B = 52, ph = 250;
  struct LegendItem {
    std::string name, color, dash;
    double width, x, y;
  };
  std::vector<LegendItem> legend;
  for (const auto& se : c.series) legend.push_back({se.name, se.color, se.dash, se.width, 0, 0});
  for (const auto& g : c.guides) legend.push_back({g.name, g.color, g.dash, 1.5, 0, 0});
  double lx = L, ly = 20;
  for (auto& item : legend) {
    const double w = 32 + 7.4 * static_cast<double>(item.name.size()) + 22;
    if (lx > L && lx + w > W - R) {
      lx = L;
      ly += 22;
    }
    item.x = lx;
    item.y = ly;
    lx += w;
  }
  const bool label_marks = !c.marks.empty() && (W - L - R) / static_cast<double>(c.marks.size()) >= 28;
  const double T = ly + 20 + (label_marks ? 14 : 0);
  const double H = T + ph + B, pw = W - L - R;
  const double x0 = c.x_min, x1 = c.x_max > c.x_min ? c.x_max : c.x_min + 1;
  const double y0 = c.y_min, y1 = c.y_max > c.y_min ? c.y_max : c.y_min + 1;
  const auto X = [&](double x) { return L + (x - x0) / (x1 - x0) * pw; };
  const auto Y = [&](double y) { return T + (1.0 - (y - y0) / (y1 - y0)) * ph; };
  const auto f1 = [](double v) { return fixed(v, 1); };

  std::ostringstream s;
  s << "<svg class=\"chart\" viewBox=\"0 0 " << W << " " << H << "\" role=\"img\" aria-label=\""
    << html_escape(c.title) << "\" xmlns=\"http://www.w3.org/2000/svg\">\n";
  s << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"#fbfcfe\" stroke=\"#d9dee5\"/>\n";

  // Grid and ticks.
  const auto yt = nice_ticks(y0, y1, 6, false);
  const double ystep = yt.size() > 1 ? yt[1] - yt[0] : 1;
  for (const double v : yt) {
    s << "<line x1=\"" << L << "\" x2=\"" << L + pw << "\" y1=\"" << f1(Y(v)) << "\" y2=\"" << f1(Y(v))
      << "\" stroke=\"#e6e9ef\"/>";
    s << "<text x=\"" << L - 8 << "\" y=\"" << f1(Y(v) + 4) << "\" text-anchor=\"end\" class=\"tick\">"
      << tick_label(v, ystep, c.y_percent) << "</text>\n";
  }
  const auto xt = nice_ticks(x0, x1, 10, c.x_integer);
  const double xstep = xt.size() > 1 ? xt[1] - xt[0] : 1;
  for (const double v : xt) {
    s << "<line x1=\"" << f1(X(v)) << "\" x2=\"" << f1(X(v)) << "\" y1=\"" << T + ph << "\" y2=\"" << T + ph + 5
      << "\" stroke=\"#8a94a3\"/>";
    s << "<text x=\"" << f1(X(v)) << "\" y=\"" << T + ph + 20 << "\" text-anchor=\"middle\" class=\"tick\">"
      << tick_label(v, xstep, false) << "</text>\n";
  }

  // Vertical separators (sessions), labelled above the plot when there is room.
  for (const auto& [x, label] : c.marks) {
    if (x < x0 || x > x1) continue;
    s << "<line x1=\"" << f1(X(x)) << "\" x2=\"" << f1(X(x)) << "\" y1=\"" << T << "\" y2=\"" << T + ph
      << "\" stroke=\"#c7ced8\" stroke-dasharray=\"2 3\"/>";
    if (label_marks)
      s << "<text x=\"" << f1(X(x)) << "\" y=\"" << T - 5 << "\" text-anchor=\"middle\" class=\"mark\">"
        << html_escape(label)
        << "</text>";
    s << "\n";
  }

  // Guides.
  for (const auto& g : c.guides) {
    if (g.y < y0 || g.y > y1) continue;
    s << "<line x1=\"" << L << "\" x2=\"" << L + pw << "\" y1=\"" << f1(Y(g.y)) << "\" y2=\"" << f1(Y(g.y))
      << "\" stroke=\"" << g.color << "\" stroke-width=\"1.5\" stroke-dasharray=\"" << g.dash << "\"/>\n";
  }

  // Series.
  for (const auto& se : c.series) {
    std::ostringstream d;
    bool pen = false;
    std::size_t drawn = 0;
    for (const auto& [x, y] : se.points) {
      if (!y) {
        pen = false;
        continue;
      }
      d << (pen ? " L" : " M") << f1(X(x)) << " " << f1(Y(std::clamp(*y, y0, y1)));
      pen = true;
      ++drawn;
    }
    if (drawn == 0) continue;
    s << "<path d=\"" << d.str() << "\" fill=\"none\" stroke=\"" << se.color << "\" stroke-width=\"" << se.width
      << "\" stroke-linejoin=\"round\" stroke-linecap=\"round\"";
    if (!se.dash.empty()) s << " stroke-dasharray=\"" << se.dash << "\"";
    s << "/>\n";
    if (se.markers || drawn == 1)
      for (const auto& [x, y] : se.points)
        if (y)
          s << "<circle cx=\"" << f1(X(x)) << "\" cy=\"" << f1(Y(std::clamp(*y, y0, y1))) << "\" r=\"3\" fill=\"#fff\""
            << " stroke=\"" << se.color << "\" stroke-width=\"1.5\"/>";
    s << "\n";
  }

  // Axis labels.
  s << "<text x=\"" << L + pw / 2 << "\" y=\"" << H - 10 << "\" text-anchor=\"middle\" class=\"axis\">"
    << html_escape(c.x_label) << "</text>\n";
  s << "<text transform=\"translate(16 " << T + ph / 2 << ") rotate(-90)\" text-anchor=\"middle\" class=\"axis\">"
    << html_escape(c.y_label) << "</text>\n";

  // Legend, left to right above the plot.
  for (const auto& item : legend) {
    s << "<line x1=\"" << item.x << "\" x2=\"" << item.x + 26 << "\" y1=\"" << item.y << "\" y2=\"" << item.y
      << "\" stroke=\"" << item.color << "\" stroke-width=\"" << item.width << "\"";
    if (!item.dash.empty()) s << " stroke-dasharray=\"" << item.dash << "\"";
    s << "/><text x=\"" << item.x + 32 << "\" y=\"" << item.y + 4 << "\" class=\"legend\">" << html_escape(item.name)
      << "</text>\n";
  }
  s << "</svg>\n";
  return s.str();
}

const char* kPageCss = R"css(
section{background:var(--card);border:1px solid var(--line);border-radius:10px;padding:20px 24px;margin:0 0 20px}
.chart .mark{font-size:10px;fill:#8a94a3}
th{font-size:12px;text-transform:uppercase;letter-spacing:.04em;color:var(--muted);font-weight:600;border-bottom:2px solid var(--line)}
td.text{text-align:left;max-width:360px;overflow-wrap:anywhere}
tr.total td{font-weight:650;border-top:2px solid var(--line)}
.bar{display:inline-block;width:140px;height:9px;background:#edf0f5;border-radius:5px;vertical-align:middle;overflow:hidden}
.bar.true i{background:#7c3aed}
.grid2{display:grid;grid-template-columns:minmax(0,5fr) minmax(0,7fr);gap:20px;align-items:start}
th,td.l{white-space:nowrap}
.grid2 th,.grid2 td{padding:6px 7px}
.grid2 .bar{width:64px}
td.name{text-align:left;min-width:110px}
section{overflow-x:auto}
)css";


std::vector<std::pair<double, std::optional<double>>> indexed(const std::vector<std::optional<double>>& v) {
  std::vector<std::pair<double, std::optional<double>>> p;
  p.reserve(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) p.emplace_back(static_cast<double>(i + 1), v[i]);
  return p;
}

std::string approval_chart(const Report& r, const Report* baseline) {
  Chart c;
  c.title = "Rolling and cumulative approval over interactions";
  c.x_min = 1;
  c.x_max = static_cast<double>(std::max<std::size_t>(r.totals.interactions, 2));
  if (baseline) c.x_max = std::max(c.x_max, static_cast<double>(baseline->totals.interactions));
  c.y_min = 0;
  c.y_max = 1;
  c.y_percent = true;
  c.x_label = "Interaction";
  c.y_label = "Approval";
  Series rolling{"Rolling " + std::to_string(r.options.window), "#2563eb", "", 2.5, false, indexed(r.rolling)};
  Series cumulative{"Cumulative", "#ea8a0b", "", 2.0, false, indexed(r.cumulative)};
  c.series.push_back(std::move(rolling));
  c.series.push_back(std::move(cumulative));
  if (r.tutor) {
    Series truth{"True approval per bin (tutor)", "#7c3aed", "3 3", 1.8, true, {}};
    for (const auto& b : r.bins)
      truth.points.emplace_back((static_cast<double>(b.first) + static_cast<double>(b.last)) / 2.0, b.true_approval);
    c.series.push_back(std::move(truth));
  }
  if (baseline)
    c.series.push_back({"Baseline rolling " + std::to_string(baseline->options.window) + " (" +
                            pct_sign(baseline->totals.approval) + " overall)",
                        "#6b7280", "7 5", 2.0, false, indexed(baseline->rolling)});
  c.guides.push_back({r.options.target, "Target " + fixed(r.options.target * 100.0, 0) + "%", "#15803d"});
  if (baseline && baseline->totals.approval)
    c.guides.push_back({*baseline->totals.approval, "Baseline overall", "#9ca3af", "2 4"});
  for (std::size_t i = 1; i < r.session_starts.size(); ++i)
    c.marks.emplace_back(static_cast<double>(r.session_starts[i].interaction) - 0.5,
                         "S" + std::to_string(r.session_starts[i].session));
  return svg_chart(c);
}

std::string update_charts(const Report& r) {
  const auto& u = r.updates;
  Chart kl;
  kl.title = "KL divergence to the reference over updates";
  kl.x_min = 1;
  kl.x_max = static_cast<double>(std::max<std::size_t>(u.count, 2));
  kl.x_label = "Update";
  kl.y_label = "KL (nats)";
  double top = 0;
  for (const auto& p : u.steps) top = std::max({top, p.kl, p.kl_max});
  kl.y_max = top > 0 ? top * 1.1 : 1.0;
  Series mean{"KL (batch mean)", "#7c3aed", "", 2.5, u.count <= 80, {}};
  Series mx{"KL max (per turn)", "#c026d3", "5 4", 1.6, false, {}};
  Chart lc;
  lc.title = "Loss and clip fraction over updates";
  lc.x_min = 1;
  lc.x_max = kl.x_max;
  lc.x_label = "Update";
  lc.y_label = "Loss / clip fraction";
  double lo = 0, hi = 1;
  Series loss{"Loss", "#0f766e", "", 2.2, u.count <= 80, {}};
  Series clip{"Clip fraction", "#ea8a0b", "", 1.8, false, {}};
  for (std::size_t i = 0; i < u.count; ++i) {
    const auto& p = u.steps[i];
    const auto x = static_cast<double>(i + 1);
    mean.points.emplace_back(x, p.kl);
    mx.points.emplace_back(x, p.kl_max);
    loss.points.emplace_back(x, p.loss);
    clip.points.emplace_back(x, p.clip_frac);
    lo = std::min(lo, p.loss);
    hi = std::max(hi, p.loss);
  }
  lc.y_min = lo < 0 ? lo * 1.1 : 0;
  lc.y_max = hi > 1 ? hi * 1.1 : 1;
  kl.series = {std::move(mean), std::move(mx)};
  if (u.mean_kl) kl.guides.push_back({*u.mean_kl, "Mean KL " + num(u.mean_kl), "#9ca3af", "6 4"});
  lc.series = {std::move(loss), std::move(clip)};
  return svg_chart(kl) + svg_chart(lc);
}

}  // namespace

std::string to_html(const Report& r, const Report* baseline) {
  const auto& t = r.totals;
  const auto target = fixed(r.options.target * 100.0, 0) + "%";
  std::ostringstream h;
  h << "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
    << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
    << "<title>Online session report" << (r.source.empty() ? "" : " \u2014 " + html_escape(r.source))
    << "</title>\n<style>" << report_base_css() << kPageCss << "</style>\n</head>\n<body>\n<main>\n";

  // Header and totals.
  h << "<header><h1>Online session report</h1><p class=\"sub\">"
    << (r.source.empty() ? std::string("Interaction log") : html_escape(r.source)) << " &middot; " << t.interactions
    << " interactions in " << t.sessions << " session" << (t.sessions == 1 ? "" : "s") << "</p></header>\n";
  h << "<div class=\"cards\">\n";
  h << html_card("Approval", pct_sign(t.approval), std::to_string(t.approved) + " YES of " + std::to_string(t.answered) +
                                                  " answered");
  h << html_card("Interactions", std::to_string(t.interactions),
            std::to_string(t.answered) + " answered, " + std::to_string(t.silent) + " silent");
  if (r.first_session && r.last_session)
    h << html_card("First \u2192 last session", pct_sign(r.first_session->approval, 0) + " \u2192 " +
                                               pct_sign(r.last_session->approval, 0),
              r.first_session->session == r.last_session->session
                  ? "session " + std::to_string(r.first_session->session) + " only"
                  : "sessions " + std::to_string(r.first_session->session) + " and " +
                        std::to_string(r.last_session->session));
  std::optional<double> best;
  for (const auto& v : r.rolling)
    if (v && (!best || *v > *best)) best = v;
  std::string crossing = "-", crossing_detail = "fewer than " + std::to_string(r.options.window) + " answers";
  if (r.target.reached_at) {
    crossing = "#" + std::to_string(*r.target.reached_at);
    crossing_detail = r.target.stays_above_from ? "first reached; stays from #" +
                                                      std::to_string(*r.target.stays_above_from)
                                                : "first reached; ends below";
  } else if (best) {
    crossing = "never";
    crossing_detail = "highest rolling " + pct_sign(best);
  }
  h << html_card("Rolling " + std::to_string(r.options.window) + " \u2265 " + target, crossing, crossing_detail);
  h << html_card("Updates", std::to_string(r.updates.count),
            "mean KL " + num(r.updates.mean_kl) + ", max " + num(r.updates.max_kl) +
                (r.updates.discarded ? ", " + std::to_string(r.updates.discarded) + " discarded" : ""));
  if (baseline) h << html_card("Baseline approval", pct_sign(baseline->totals.approval),
                          std::to_string(baseline->totals.answered) + " answered" +
                              (baseline->source.empty() ? "" : " &middot; " + html_escape(baseline->source)));
  h << "</div>\n";

  // Approval over interactions.
  h << "<section><h2>Approval over interactions</h2><p class=\"note\">Rolling approval over the last "
    << r.options.window << " answered interactions and cumulative approval after each interaction; silent turns "
    << "leave both unchanged. Dotted verticals mark session starts.</p>\n";
  if (t.interactions == 0)
    h << "<p class=\"empty\">No interactions in this log.</p>\n";
  else
    h << approval_chart(r, baseline);
  h << "</section>\n";

  // Bins.
  h << "<section><h2>Approval in bins of " << r.options.bin_size << " interactions</h2>"
    << "<p class=\"note\">Answered turns only; silent turns are counted apart.</p>\n" << html_table(bins_table(r))
    << "</section>\n";

  // Sessions and emotions side by side.
  h << "<div class=\"grid2\">\n<section><h2>Sessions</h2><p class=\"note\">First and last session with an answer "
       "highlighted.</p>\n"
    << html_table(sessions_table(r)) << "</section>\n";
  h << "<div class=\"stack\">\n<section><h2>Per emotion</h2><p class=\"note\">By the emotion shown; most shown first.</p>\n"
    << html_table(emotions_table(r)) << "</section>\n";
  // Latency.
  h << "<section><h2>Latency</h2><p class=\"note\">Milliseconds; nearest-rank percentiles. Decisions: the engine's "
       "time per turn; updates: the wall time of each applied update (off the dialogue's path).</p>\n"
    << html_table(latency_table(r)) << "</section>\n";

  h << "</div>\n</div>\n";

  // Updates.
  const auto& u = r.updates;
  h << "<section><h2>Training stability</h2><p class=\"note\">";
  if (u.count == 0) {
    h << "No applied updates";
  } else {
    h << u.count << " updates: mean KL " << num(u.mean_kl) << ", max " << num(u.max_kl) << " (largest per-turn KL "
      << num(u.max_kl_max) << "); mean loss " << num(u.mean_loss) << ", mean clip fraction " << num(u.mean_clip_frac)
      << ", mean entropy " << num(u.mean_entropy) << gradient_line(u);
  }
  h << "; " << u.discarded << " discarded.</p>\n";
  if (u.count > 0) h << update_charts(r);
  if (!u.discarded_steps.empty()) h << html_table(discarded_table(r)) << "\n";
  h << "</section>\n";

  // Tutor.
  if (r.tutor) {
    const auto& ts = *r.tutor;
    h << "<section><h2>Simulated tutor</h2><p class=\"note\">The tutor's truth: whether the shown emotion was in its "
         "accepted set, whatever it answered. Its answers may be flipped or withheld on purpose.</p>\n"
      << "<div class=\"cards\">" << html_card("True approval", pct_sign(ts.true_approval), std::to_string(ts.truthful) +
                                                                                          " of " +
                                                                                          std::to_string(ts.records) +
                                                                                          " turns")
      << html_card("Observed approval", pct_sign(t.approval), "from the answers given")
      << html_card("Flip rate", pct_sign(ts.flip_rate), std::to_string(ts.flipped) + " of " + std::to_string(ts.answered) +
                                                       " answers")
      << html_card("Silence rate", pct_sign(ts.silence_rate), std::to_string(ts.silent) + " silent") << "</div>\n"
      << "</section>\n";
  }

  // Rejected turns.
  if (!r.rejected.empty()) {
    h << "<section><h2>Last rejected turns</h2><p class=\"note\">The " << r.rejected.size()
      << " most recent turns answered NO.</p>\n" << html_table(rejected_table(r)) << "</section>\n";
  }

  if (!r.questionnaires.empty())
    h << "<section><h2>Questionnaires over time</h2><p class=\"note\">Filled in during the run "
         "(<code>grpo online --questionnaire</code>), one row per round.</p>\n"
      << html_table(questionnaire_table(r)) << "</section>\n";

  h << "<footer>grpo report &middot; approval counts answered turns only; " << t.silent
    << " silent turn" << (t.silent == 1 ? "" : "s") << " excluded</footer>\n</main>\n</body>\n</html>\n";
  return h.str();
}

}  // namespace grpo::online
