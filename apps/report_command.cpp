// grpo report: the session report of an online run (approval in bins, rolling and cumulative
// approval, sessions, emotions, KL over updates, latency) from the interaction log, as Markdown,
// JSON or a self-contained HTML page. See docs/report.md. Given a study directory (one with
// study.json, written by grpo study), the study report instead (docs/study.md).

#include "commands.hpp"

#include <grpo/online/report.hpp>
#include <grpo/study/study_report.hpp>

#include <cctype>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

namespace grpo::apps {
namespace {

struct ReportArgs {
  std::string log, format, output, baseline;
  online::ReportOptions options;
};

// --format, or the output file's extension (.html/.htm, .json; anything else Markdown).
std::string format_of(const ReportArgs& a) {
  if (!a.format.empty()) return a.format;
  auto ext = std::filesystem::path(a.output).extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".html" || ext == ".htm") return "html";
  if (ext == ".json") return "json";
  return "md";
}

void write_text(const ReportArgs& a, const std::string& text) {
  if (a.output.empty()) {
    std::cout << text << std::flush;
    return;
  }
  const std::filesystem::path out(a.output);
  std::error_code ec;
  if (out.has_parent_path()) std::filesystem::create_directories(out.parent_path(), ec);
  if (ec) throw std::runtime_error("cannot create the directory of " + a.output + ": " + ec.message());
  std::ofstream file(out, std::ios::binary | std::ios::trunc);
  if (!file) throw std::runtime_error("cannot write " + a.output);
  file << text;
  file.close();
  if (!file) throw std::runtime_error("cannot write " + a.output);
}

// A study directory: the study report (--bin, --window, --target and --baseline do not apply).
void run_study_report(const ReportArgs& a) {
  const auto report = study::compute_study_report(a.log);
  if (!a.baseline.empty()) std::cerr << "note: --baseline does not apply to a study report\n";
  const auto format = format_of(a);
  const std::string text = format == "html"   ? study::to_html(report)
                           : format == "json" ? study::to_json(report)
                                              : study::to_markdown(report);
  write_text(a, text);
  if (!a.output.empty())
    std::cerr << "wrote " << a.output << " (" << format << ", study " << report.name << ", "
              << report.participants.size() << " participants, " << report.present_sessions << " of "
              << report.expected_sessions << " sessions)\n";
}

void run_report(const ReportArgs& a) {
  std::error_code ec;
  if (std::filesystem::is_directory(a.log, ec)) {
    if (!std::filesystem::exists(std::filesystem::path(a.log) / "study.json", ec))
      throw std::runtime_error(a.log + " is a directory without study.json (expected an interaction log or a study directory)");
    run_study_report(a);
    return;
  }
  const auto report = online::load_report(a.log, a.options);
  std::optional<online::Report> baseline;
  if (!a.baseline.empty()) baseline = online::load_report(a.baseline, a.options);
  const auto format = format_of(a);
  if (baseline && format != "html") std::cerr << "note: --baseline is only drawn in the HTML report\n";
  const std::string text = format == "html"   ? online::to_html(report, baseline ? &*baseline : nullptr)
                           : format == "json" ? online::to_json(report)
                                              : online::to_markdown(report);
  write_text(a, text);
  if (!a.output.empty())
    std::cerr << "wrote " << a.output << " (" << format << ", " << report.totals.interactions << " interactions)\n";
}

}  // namespace

void add_report_command(CLI::App& app) {
  auto a = std::make_shared<ReportArgs>();
  auto* cmd = app.add_subcommand(
      "report", "Session report of an online run from its interaction log, or a study's report from its directory (md, json, html)");
  cmd->add_option("log", a->log, "Interaction log (JSONL) written by grpo online, or a study directory (with study.json)")
      ->required()
      ->check(CLI::ExistingPath);
  cmd->add_option("--format", a->format, "md, json or html (default: from --output's extension, else md)")
      ->check(CLI::IsMember({"md", "json", "html"}));
  cmd->add_option("--output,-o", a->output, "Write here instead of stdout");
  cmd->add_option("--baseline", a->baseline, "A baseline run's log: its rolling approval is drawn dashed (html)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--bin", a->options.bin_size, "Interactions per bin")->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--window", a->options.window, "Answered interactions in the rolling window")
      ->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--target", a->options.target, "Approval the rolling window is checked against")
      ->check(CLI::Range(0.0, 1.0))->capture_default_str();
  cmd->callback([a] { run_report(*a); });
}

}  // namespace grpo::apps
