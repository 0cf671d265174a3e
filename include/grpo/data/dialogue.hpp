#pragma once
/// \file
/// Labelled human-robot dialogue turns: the record, its classifier input text, and the JSONL and
/// CSV files that hold them.
///
/// JSONL (`.jsonl`, `.ndjson`): one JSON object per line, blank lines skipped, UTF-8:
///
///     {"id": "synth-00042", "human": "Should we draw a circle?", "robot": "Together? Yes! Let's color them!",
///      "emotion": "joy_hope", "topic": "drawing shapes", "style": "question"}
///
/// - `human`, `robot` (required): strings, not empty or all whitespace.
/// - `emotion` (required): a label string of the LabelSet (machine name, display name or alias,
///   any case, e.g. "joy_hope" or "Joy/Hope").
/// - `id`, `topic`, `style` (optional): strings; a missing id becomes "<file stem>:<line>". Ids
///   must be unique within a file. Other keys are ignored.
///
/// CSV (`.csv`): RFC 4180. The first row is a header naming the same fields in any order (`human`,
/// `robot`, `emotion` required; `id`, `topic`, `style` optional; other columns ignored). Fields
/// holding commas, quotes or line breaks are quoted with `"`, a quote inside one doubled (`""`).
/// CRLF or LF line ends; a UTF-8 byte-order mark is skipped; blank lines are skipped.
///
/// Every error is a std::runtime_error whose message starts with `FILE:LINE:` (the line where the
/// bad record starts) and says what is wrong: malformed JSON, a missing field, an empty
/// utterance, an unknown label (with the valid ones), a duplicate id, a row with the wrong number
/// of fields, an unterminated quote.
///
/// write_jsonl() writes the fields in the order id, human, robot, emotion, topic, style, with the
/// emotion as the label's machine name.

#include "grpo/data/labels.hpp"

#include <string>
#include <string_view>
#include <vector>

namespace grpo::data {

/// One labelled turn: what the human said, what the robot replied, and the emotion to display.
///
/// Example:
///
///     grpo::data::DialogueRecord r{"ex-1", "Should we draw a circle?", "Together? Yes! Let's color them!",
///                                  4, "drawing shapes", "question"};
///     grpo::data::format_text(r);  // "HUMAN: Should we draw a circle? ROBOT: Together? Yes! Let's color them!"
struct DialogueRecord {
  std::string id;     ///< unique within a data set
  std::string human;  ///< the human's utterance
  std::string robot;  ///< the robot's reply
  int emotion = -1;   ///< class index in the LabelSet
  std::string topic;  ///< conversation topic ("" when unknown)
  std::string style;  ///< interaction style ("" when unknown)

  bool operator==(const DialogueRecord& o) const {
    return id == o.id && human == o.human && robot == o.robot && emotion == o.emotion && topic == o.topic &&
           style == o.style;
  }
  bool operator!=(const DialogueRecord& o) const { return !(*this == o); }
};

/// The classifier input of the paper: "HUMAN: {human} ROBOT: {robot}".
std::string format_text(const DialogueRecord& record);
/// The same from the two utterances.
std::string format_text(std::string_view human, std::string_view robot);

/// Reads a data file, JSONL or CSV by its extension (.jsonl/.ndjson or .csv, any case).
std::vector<DialogueRecord> read_dialogues(const std::string& path, const LabelSet& labels);
/// Reads a JSONL file.
std::vector<DialogueRecord> read_jsonl(const std::string& path, const LabelSet& labels);
/// Reads a CSV file.
std::vector<DialogueRecord> read_csv(const std::string& path, const LabelSet& labels);
/// Parses JSONL text; `source` names it in errors (and in default ids).
std::vector<DialogueRecord> parse_jsonl(std::string_view text, const LabelSet& labels, const std::string& source);
/// Parses CSV text; `source` names it in errors (and in default ids).
std::vector<DialogueRecord> parse_csv(std::string_view text, const LabelSet& labels, const std::string& source);

/// The JSONL text of `records` (one object per line, emotion as a machine name). Throws
/// std::invalid_argument for an emotion outside the label set.
std::string to_jsonl(const std::vector<DialogueRecord>& records, const LabelSet& labels);
/// Writes to_jsonl() to `path` atomically (a temporary file in the same directory, renamed).
void write_jsonl(const std::string& path, const std::vector<DialogueRecord>& records, const LabelSet& labels);

}  // namespace grpo::data
