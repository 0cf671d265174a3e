// Our SentencePiece reader and unigram encoder against libsentencepiece 0.1.97 (through the grpo_spm
// module), the protobuf reader's error handling and the trainer.

#include <doctest/doctest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "grpo/text/reference_sentencepiece.hpp"
#include "grpo/text/sentencepiece.hpp"
#include "grpo/text/trainer.hpp"
#include "test_util.hpp"
#include "text/protobuf_wire.hpp"
#include "text/spm_library.hpp"

#include "spm_support.hpp"

namespace {

using grpo::test::TempDir;
using grpo::text::PieceType;
using grpo::text::ReferenceSentencePiece;
using grpo::text::SentencePieceModel;
using grpo::text::SentencePieceProcessor;
namespace spm = grpo::test::spm;

using grpo::test::spm::have_reference;

std::string escape(std::string_view s) {
  std::ostringstream os;
  os << '"';
  for (unsigned char c : s.substr(0, 80)) {
    if (c >= 0x20 && c < 0x7F && c != '"' && c != '\\') {
      os << c;
    } else {
      static const char* hex = "0123456789ABCDEF";
      os << "\\x" << hex[c >> 4] << hex[c & 15];
    }
  }
  if (s.size() > 80) os << "...(" << s.size() << " bytes)";
  os << '"';
  return os.str();
}

template <class T>
std::string join(const std::vector<T>& v) {
  std::ostringstream os;
  os << '[';
  for (std::size_t i = 0; i < v.size() && i < 40; ++i) os << (i ? " " : "") << v[i];
  if (v.size() > 40) os << " ...";
  os << ']';
  return os.str();
}

template <>
std::string join(const std::vector<std::string>& v) {
  std::string out = "[";
  for (std::size_t i = 0; i < v.size() && i < 40; ++i) out += (i ? " " : "") + escape(v[i]);
  return out + "]";
}

// Every text of `texts` through both implementations: ids, pieces, normalized text, and the decode
// of the ids. Returns the number of texts compared; fails with the first differences.
std::size_t compare_with_reference(const SentencePieceProcessor& ours, const ReferenceSentencePiece& ref,
                                   const std::vector<std::string>& texts) {
  std::vector<std::string> failures;
  for (const auto& t : texts) {
    const auto a = ours.encode(t), b = ref.encode(t);
    if (a != b) failures.push_back("encode " + escape(t) + ": ours " + join(a) + " libsentencepiece " + join(b));
    const auto pa = ours.encode_pieces(t), pb = ref.encode_pieces(t);
    if (pa != pb) failures.push_back("pieces " + escape(t) + ": ours " + join(pa) + " libsentencepiece " + join(pb));
    const auto na = ours.normalize(t), nb = ref.normalize(t);
    if (na != nb) failures.push_back("normalize " + escape(t) + ": ours " + escape(na) + " libsentencepiece " + escape(nb));
    const auto da = ours.decode(b), db = ref.decode(b);
    if (da != db) failures.push_back("decode of " + escape(t) + ": ours " + escape(da) + " libsentencepiece " + escape(db));
  }
  std::string report;
  for (std::size_t i = 0; i < failures.size() && i < 8; ++i) report += "\n  " + failures[i];
  INFO(failures.size() << " differences over " << texts.size() << " texts of " << ours.source() << ":" << report);
  CHECK(failures.empty());
  return texts.size();
}

// The corpus, odd strings, case variants, concatenations, random byte strings and random strings of
// interesting characters.
std::vector<std::string> comparison_texts() {
  std::vector<std::string> texts = spm::corpus_lines();
  const auto odd = spm::odd_strings();
  texts.insert(texts.end(), odd.begin(), odd.end());
  const auto lines = spm::corpus_lines();
  for (std::size_t i = 0; i + 1 < lines.size(); i += 5) {
    std::string upper = lines[i], lower = lines[i];
    for (auto& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    for (auto& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    texts.push_back(upper);
    texts.push_back(lower);
    texts.push_back(lines[i] + " " + lines[i + 1]);
    texts.push_back(lines[i] + lines[i + 1]);
  }
  std::mt19937 rng(7);
  for (int i = 0; i < 150; ++i) {  // arbitrary bytes, mostly malformed UTF-8
    std::string s(1 + rng() % 24, '\0');
    for (auto& c : s) c = static_cast<char>(rng() % 256);
    texts.push_back(s);
  }
  const std::vector<std::string> pool = {"a", "e", "t", " ", "  ", "\t", ".", ",", "!", "é", "ï", "ß", "Ｆ", "１", "①",
                                         "ﬁ", "😀", "☃", "中", "\xE2\x96\x81", "\xC2\xA0", "\xE3\x80\x80", "\xFF",
                                         "\xE2\x80\x8B", "<emo>", "caf", "HUMAN:", "7", "42", "[MASK]", "\xF0\x9F"};
  for (int i = 0; i < 150; ++i) {  // random mixtures of characters the normalizer treats specially
    std::string s;
    for (std::size_t k = 0, n = 1 + rng() % 30; k < n; ++k) s += pool[rng() % pool.size()];
    texts.push_back(s);
  }
  return texts;
}

// Random id sequences (every piece type) decoded by both.
void compare_decode(const SentencePieceProcessor& ours, const ReferenceSentencePiece& ref) {
  std::mt19937 rng(11);
  int differences = 0;
  std::string first;
  for (int i = 0; i < 200; ++i) {
    std::vector<int> ids(rng() % 20);
    for (auto& id : ids) id = static_cast<int>(rng() % static_cast<unsigned>(ours.size()));
    const auto a = ours.decode(ids), b = ref.decode(ids);
    if (a != b && differences++ == 0) first = join(ids) + ": ours " + escape(a) + " libsentencepiece " + escape(b);
  }
  // Every sequence of up to three ids drawn from the pieces decode treats specially: U+2581 alone, a
  // piece starting with it, one without it, control, unknown, user-defined and byte pieces.
  std::vector<int> special;
  const auto add = [&](int id) {
    if (id >= 0 && std::find(special.begin(), special.end(), id) == special.end()) special.push_back(id);
  };
  add(ours.find_piece("\xE2\x96\x81").value_or(-1));
  for (int id = 0; id < ours.size(); ++id) {
    const auto& p = ours.id_to_piece(id);
    const auto t = ours.type(id);
    if (t == PieceType::kNormal && p.rfind("\xE2\x96\x81", 0) == 0 && p.size() > 3 && special.size() < 3) add(id);
  }
  for (int id = 0, normal = 0, suffix = 0, control = 0, user = 0; id < ours.size(); ++id) {
    const auto t = ours.type(id);
    const auto& p = ours.id_to_piece(id);
    const bool ends_ws = p.size() > 3 && p.compare(p.size() - 3, 3, "\xE2\x96\x81") == 0;
    if (t == PieceType::kNormal && p.find("\xE2\x96\x81") == std::string::npos && normal++ < 1) add(id);
    if (t == PieceType::kNormal && ends_ws && suffix++ < 1) add(id);
    if (t == PieceType::kControl && control++ < 1) add(id);
    if (t == PieceType::kUserDefined && user++ < 1) add(id);
    if (t == PieceType::kUnknown) add(id);
    if (t == PieceType::kByte && (p == "<0xE2>" || p == "<0x98>" || p == "<0x83>" || p == "<0x41>")) add(id);
  }
  std::vector<std::vector<int>> seqs = {{}};
  for (int len = 1; len <= 3; ++len) {
    std::vector<std::vector<int>> next;
    for (const auto& s : seqs)
      if (static_cast<int>(s.size()) == len - 1)
        for (int id : special) {
          next.push_back(s);
          next.back().push_back(id);
        }
    seqs.insert(seqs.end(), next.begin(), next.end());
  }
  for (const auto& ids : seqs) {
    const auto a = ours.decode(ids), b = ref.decode(ids);
    if (a != b && differences++ == 0) first = join(ids) + ": ours " + escape(a) + " libsentencepiece " + escape(b);
  }
  INFO("first difference: " << first << " (" << seqs.size() << " short sequences of ids " << join(special) << ")");
  CHECK(differences == 0);
}

void compare_model(const std::string& variant) {
  const auto& path = spm::trained_model(variant);
  const auto ours = SentencePieceProcessor::load(path);
  const auto ref = ReferenceSentencePiece::load(path);
  REQUIRE(ours.size() == ref.size());
  const auto n = compare_with_reference(ours, ref, comparison_texts());
  compare_decode(ours, ref);
  MESSAGE(variant << ": " << n << " texts compared id for id (" << ours.size() << " pieces)");
}

}  // namespace

TEST_CASE("SentencePieceProcessor gives libsentencepiece's ids on a trained unigram model (nmt_nfkc)") {
  if (!have_reference()) return;
  compare_model("default");
}

TEST_CASE("SentencePieceProcessor matches libsentencepiece with user-defined symbols") {
  if (!have_reference()) return;
  compare_model("user_defined");
  const auto ours = SentencePieceProcessor::load(spm::trained_model("user_defined"));
  const auto emo = ours.find_piece("<emo>");
  REQUIRE(emo.has_value());
  CHECK(ours.type(*emo) == PieceType::kUserDefined);
  // A user-defined symbol stays one piece inside a word and is not normalized.
  const auto ids = ours.encode("x<emo>y");
  CHECK(std::find(ids.begin(), ids.end(), *emo) != ids.end());
}

TEST_CASE("SentencePieceProcessor matches libsentencepiece with byte_fallback") {
  if (!have_reference()) return;
  compare_model("byte_fallback");
  const auto ours = SentencePieceProcessor::load(spm::trained_model("byte_fallback"));
  // ☃ is not in the corpus: it becomes its three UTF-8 bytes, and decodes back.
  const auto pieces = ours.encode_pieces("\xE2\x98\x83");
  REQUIRE(pieces.size() >= 3);
  CHECK(pieces[pieces.size() - 3] == "<0xE2>");
  CHECK(pieces[pieces.size() - 2] == "<0x98>");
  CHECK(pieces[pieces.size() - 1] == "<0x83>");
  CHECK(ours.decode(ours.encode("snow \xE2\x98\x83 man")) == "snow \xE2\x98\x83 man");
}

TEST_CASE("SentencePieceProcessor matches libsentencepiece under other normalizer settings") {
  if (!have_reference()) return;
  for (std::string variant : {"identity", "nfkc_cf", "keep_whitespace", "no_dummy_prefix", "suffix", "split_digits"}) {
    CAPTURE(variant);
    compare_model(variant);
  }
}

TEST_CASE("special ids, piece lookups and the DeBERTa-v3 layout of a trained model") {
  if (!have_reference()) return;
  const auto spm = SentencePieceProcessor::load(spm::trained_model("default"));
  CHECK(spm.id_to_piece(0) == "[PAD]");
  CHECK(spm.id_to_piece(1) == "[CLS]");
  CHECK(spm.id_to_piece(2) == "[SEP]");
  CHECK(spm.id_to_piece(3) == "[UNK]");
  CHECK(spm.pad_id() == 0);
  CHECK(spm.bos_id() == 1);
  CHECK(spm.eos_id() == 2);
  CHECK(spm.unk_id() == 3);
  CHECK(spm.type(1) == PieceType::kControl);
  CHECK(spm.type(3) == PieceType::kUnknown);
  CHECK(spm.piece_to_id("[CLS]") == 1);
  CHECK(spm.piece_to_id("no such piece") == 3);
  CHECK_FALSE(spm.find_piece("no such piece").has_value());
  for (int id = 0; id < spm.size(); ++id) CHECK(spm.piece_to_id(spm.id_to_piece(id)) == id);
  CHECK_THROWS_AS(spm.id_to_piece(spm.size()), std::out_of_range);
  CHECK_THROWS_AS(spm.id_to_piece(-1), std::out_of_range);
  const auto& ts = spm.model().trainer_spec;
  CHECK(ts.model_type == 1);
  CHECK(ts.bos_piece == "[CLS]");
  CHECK(ts.unk_piece == "[UNK]");
  CHECK(ts.pad_id == 0);
  CHECK(ts.unk_id == 3);
  CHECK(spm.model().normalizer_spec.name == "nmt_nfkc");
  CHECK(spm.model().normalizer_spec.precompiled_charsmap.size() > 1000);
}

TEST_CASE("normalize applies the charsmap, whitespace rules and the dummy prefix") {
  if (!have_reference()) return;
  const auto spm = SentencePieceProcessor::load(spm::trained_model("default"));
  const std::string ws = "\xE2\x96\x81";
  CHECK(spm.normalize("") == "");
  CHECK(spm.normalize("   ") == "");
  CHECK(spm.normalize("  Hello   world ") == ws + "Hello" + ws + "world");
  CHECK(spm.normalize("\xEF\xBC\xA6\xEF\xBD\x95\xEF\xBD\x8C\xEF\xBD\x8C") == ws + "Full");  // full-width -> ASCII
  CHECK(spm.normalize("\xE2\x91\xA0") == ws + "1");                                         // ① -> 1
  CHECK(spm.normalize("\xEF\xAC\x81") == ws + "fi");                                        // ﬁ ligature
  CHECK(spm.normalize("a\xFF" "b") == ws + "a\xEF\xBF\xBD" "b");                             // malformed byte -> U+FFFD
  const auto keep = SentencePieceProcessor::load(spm::trained_model("keep_whitespace"));
  CHECK(keep.normalize(" a  b ") == ws + ws + "a" + ws + ws + "b" + ws);
  const auto suffix = SentencePieceProcessor::load(spm::trained_model("suffix"));
  CHECK(suffix.normalize("a b") == "a" + ws + "b" + ws);
}

TEST_CASE("decode drops control pieces, writes the unknown surface and round-trips plain text") {
  if (!have_reference()) return;
  const auto spm = SentencePieceProcessor::load(spm::trained_model("default"));
  const auto ref = ReferenceSentencePiece::load(spm::trained_model("default"));
  int round_trips = 0;
  for (const auto& line : spm::corpus_lines()) {
    bool plain = line.find("  ") == std::string::npos && line.front() != ' ' && line.back() != ' ';
    for (unsigned char c : line) plain = plain && c >= 0x20 && c < 0x7F;
    if (!plain) continue;
    CHECK(spm.decode(spm.encode(line)) == line);
    ++round_trips;
  }
  CHECK(round_trips > 100);
  auto ids = spm.encode("I love music");
  auto with_specials = ids;
  with_specials.insert(with_specials.begin(), 1);
  with_specials.push_back(2);
  with_specials.push_back(0);
  CHECK(spm.decode(with_specials) == "I love music");
  CHECK(spm.decode({}) == "");
  // An unknown character decodes as " ⁇ ", as libsentencepiece does.
  const auto snow = spm.encode("a \xE2\x98\x83\xE2\x98\x83 b");
  CHECK(std::count(snow.begin(), snow.end(), 3) == 1);  // one merged unknown run
  CHECK(spm.decode(snow) == ref.decode(snow));
  CHECK(spm.decode(snow).find(" \xE2\x81\x87 ") != std::string::npos);
  CHECK_THROWS_AS(spm.decode({spm.size()}), std::out_of_range);
}

TEST_CASE("a parsed model serializes and parses back equal, and libsentencepiece reads what we write") {
  if (!have_reference()) return;
  const auto bytes = grpo::test::read_file(spm::trained_model("user_defined"));
  const auto model = SentencePieceModel::parse(bytes, "user_defined.model");
  const auto again = SentencePieceModel::parse(model.serialize(), "reserialized");
  REQUIRE(again.pieces.size() == model.pieces.size());
  for (std::size_t i = 0; i < model.pieces.size(); ++i) {
    CHECK(again.pieces[i].piece == model.pieces[i].piece);
    CHECK(again.pieces[i].score == model.pieces[i].score);
    CHECK(again.pieces[i].type == model.pieces[i].type);
  }
  CHECK(again.trainer_spec.user_defined_symbols == model.trainer_spec.user_defined_symbols);
  CHECK(again.normalizer_spec.precompiled_charsmap == model.normalizer_spec.precompiled_charsmap);
  CHECK(again.serialize() == model.serialize());
  TempDir dir;
  grpo::test::write_file(dir / "re.model", model.serialize());
  const auto ours = SentencePieceProcessor::load((dir / "re.model").string());
  const auto ref = ReferenceSentencePiece::load((dir / "re.model").string());
  compare_with_reference(ours, ref, spm::odd_strings());
}

namespace {

// A hand-made unigram model with an identity normalizer (no charsmap).
SentencePieceModel handmade_model() {
  SentencePieceModel m;
  m.trainer_spec.unk_id = 0;
  m.normalizer_spec.name = "identity";
  const std::string ws = "\xE2\x96\x81";
  m.pieces = {{"<unk>", 0, PieceType::kUnknown}, {"<s>", 0, PieceType::kControl}, {"</s>", 0, PieceType::kControl},
              {ws, -2.0f, PieceType::kNormal},     {"a", -1.0f, PieceType::kNormal},   {"b", -1.0f, PieceType::kNormal},
              {"ab", -1.5f, PieceType::kNormal},   {ws + "a", -1.2f, PieceType::kNormal},
              {"c", -1.0f, PieceType::kNormal},    {"d", -1.0f, PieceType::kNormal},   {"cd", -2.0f, PieceType::kNormal},
              {"<emo>", 0, PieceType::kUserDefined}, {"e", -1.0f, PieceType::kNormal},
              {"unused", -0.1f, PieceType::kUnused}, {"u", -3.0f, PieceType::kNormal}, {"n", -3.0f, PieceType::kNormal},
              {"s", -3.0f, PieceType::kNormal},     {"d" + ws, -0.5f, PieceType::kNormal},
              // 18..24: pieces where the unknown penalty and the user-defined bonus decide the path.
              {"x", -1.0f, PieceType::kNormal},     {"xq", -13.5f, PieceType::kNormal}, {"<em", -1.0f, PieceType::kNormal},
              {"o>", -1.0f, PieceType::kNormal},    {"<hi>", 0, PieceType::kUserDefined}, {"<hi>!", -0.5f, PieceType::kNormal},
              {"!", -1.0f, PieceType::kNormal}};
  return m;
}

}  // namespace

TEST_CASE("Viterbi on a hand-made model: best path, ties, user-defined symbols, unused pieces, unknown runs") {
  const auto spm = SentencePieceProcessor::from_model(handmade_model(), "handmade");
  using V = std::vector<int>;
  CHECK(spm.encode("ab") == V{7, 5});           // ▁a b (-2.2) beats ▁ ab (-3.5) and ▁ a b (-4)
  CHECK(spm.encode("cd") == V{3, 10});          // tie at -4: ▁ cd is found first and kept
  CHECK(spm.encode("e<emo>e") == V{3, 12, 11, 12});
  CHECK(spm.encode("unused") == V{3, 14, 15, 14, 16, 12, 9});  // the piece "unused" is UNUSED
  CHECK(spm.encode_pieces("zz yy") == std::vector<std::string>{"\xE2\x96\x81", "zz", "\xE2\x96\x81", "yy"});
  CHECK(spm.encode("zz") == V{3, 0});           // one unknown id for the run
  CHECK(spm.encode("xq") == V{3, 19});
  // A user-defined piece scores length * max_score - 0.1 where max_score starts at FLT_MIN, so with
  // only negative scores it is about -0.1: it beats "<em" "o>" (-2) but loses to "<hi>!" (-0.5).
  CHECK(spm.encode("<emo>") == V{3, 11});
  CHECK(spm.encode("<hi>!") == V{3, 23});
  CHECK(spm.encode("<hi>") == V{3, 22});
  CHECK(spm.decode({3, 0, 4}) == " \xE2\x81\x87 a");
  CHECK(spm.decode_pieces({"\xE2\x96\x81" "a", "b", "\xE2\x96\x81", "zz"}) == "ab zz");
  CHECK(spm.unk_id() == 0);
  CHECK(spm.bos_id() == 1);
  CHECK(spm.pad_id() == -1);  // no <pad> piece
  if (!have_reference()) return;
  TempDir dir;
  const auto path = (dir / "handmade.model").string();
  grpo::test::write_file(path, handmade_model().serialize());
  const auto ref = ReferenceSentencePiece::load(path);
  compare_with_reference(spm, ref,
                         {"ab", "cd", "e<emo>e", "unused", "zz yy", "abcd", "a b c d", "<emo><emo>", "dd", "ababab",
                          "cdcd ab", "x", "\xE2\x96\x81", "a  b", "<emo", "emo>", "xq", "xqq", "qxq", "<emo>",
                          "<hi>!", "<hi>", "<hi>!!", "!<hi>", "<em<emo>o>"});
  compare_decode(spm, ref);
}

TEST_CASE("scores: a user-defined piece gets length_in_bytes * max_score - 0.1, an unknown one min_score - 10") {
  SentencePieceModel m;
  m.normalizer_spec.name = "identity";
  m.pieces = {{"<unk>", 0, PieceType::kUnknown}, {"\xE2\x96\x81", -1.0f, PieceType::kNormal},
              {"x", -1.0f, PieceType::kNormal},      {"p", 0.5f, PieceType::kNormal},
              {"\xE2\x98\x83", 0, PieceType::kUserDefined}, {"\xE2\x98\x83x", 0.0f, PieceType::kNormal}};
  const auto spm = SentencePieceProcessor::from_model(m, "bonus");
  // "☃" is 3 bytes: 3 * 0.5 - 0.1 = 1.4, so ▁ ☃ x (-0.6) beats ▁ ☃x (-1). Counting characters
  // (1 * 0.5 - 0.1 = 0.4) would give -1.6 and the other path.
  CHECK(spm.encode("\xE2\x98\x83x") == std::vector<int>{1, 4, 2});

  // An unknown character scores min_score - 10 (-3 - 10 here): ▁ qz (-4) beats ▁ q z (-1 - 13 + 8).
  SentencePieceModel u;
  u.normalizer_spec.name = "identity";
  u.pieces = {{"<unk>", 0, PieceType::kUnknown}, {"\xE2\x96\x81", -1.0f, PieceType::kNormal},
              {"qz", -3.0f, PieceType::kNormal}, {"z", 8.0f, PieceType::kNormal}};
  const auto unk = SentencePieceProcessor::from_model(u, "unk-penalty");
  CHECK(unk.encode("qz") == std::vector<int>{1, 2});
  CHECK(unk.encode("qqz") == std::vector<int>{1, 0, 2});
  if (!have_reference()) return;
  TempDir dir;
  grpo::test::write_file(dir / "bonus.model", m.serialize());
  grpo::test::write_file(dir / "unk.model", u.serialize());
  compare_with_reference(spm, ReferenceSentencePiece::load((dir / "bonus.model").string()),
                         {"\xE2\x98\x83x", "x\xE2\x98\x83", "\xE2\x98\x83\xE2\x98\x83x", "p\xE2\x98\x83xp"});
  compare_with_reference(unk, ReferenceSentencePiece::load((dir / "unk.model").string()),
                         {"qz", "qqz", "zq", "qzqz", "q", "zzqq", "qz zq"});
}

TEST_CASE("byte fallback on a hand-made model") {
  auto m = handmade_model();
  m.trainer_spec.byte_fallback = true;
  for (int b = 0; b < 256; ++b) {
    char name[8];
    std::snprintf(name, sizeof name, "<0x%02X>", b);
    m.pieces.push_back({name, 0, PieceType::kByte});
  }
  const auto spm = SentencePieceProcessor::from_model(m, "handmade-bytes");
  const int b0 = spm.piece_to_id("<0x00>");
  const auto ids = spm.encode("a\xC3\xA9");  // é is not a piece
  CHECK(ids == std::vector<int>{7, b0 + 0xC3, b0 + 0xA9});
  CHECK(spm.decode(ids) == "a\xC3\xA9");
  CHECK(spm.decode({b0 + 0xC3}) == "\xEF\xBF\xBD");            // a lone lead byte -> U+FFFD
  CHECK(spm.decode({b0 + 0x41, 4}) == "Aa");                    // bytes then a normal piece
  if (!have_reference()) return;
  TempDir dir;
  const auto path = (dir / "bytes.model").string();
  grpo::test::write_file(path, m.serialize());
  const auto ref = ReferenceSentencePiece::load(path);
  compare_with_reference(spm, ref, {"a\xC3\xA9", "zz", "\xE2\x98\x83", "a\xFF", "\xF0\x9F\x98\x80 ab", std::string("\0x", 2)});
  compare_decode(spm, ref);
}

TEST_CASE("a truncated, malformed or garbage model file is refused with the file name and offset") {
  const auto bytes = handmade_model().serialize();
  // A cut inside the last field.
  try {
    SentencePieceProcessor::from_bytes(std::string_view(bytes).substr(0, bytes.size() - 1), "cut.model");
    FAIL("a truncated model loaded");
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    CHECK(msg.find("cut.model") != std::string::npos);
    CHECK(msg.find("at byte") != std::string::npos);
  }
  // Every prefix either loads (a cut between fields is a valid, shorter message) or throws
  // std::runtime_error; none reads out of bounds (run under ASan to see).
  int refused = 0;
  for (std::size_t n = 0; n < bytes.size(); ++n) {
    try {
      SentencePieceProcessor::from_bytes(std::string_view(bytes).substr(0, n), "prefix");
    } catch (const std::runtime_error&) {
      ++refused;
    }
  }
  CHECK(refused > static_cast<int>(bytes.size()) * 8 / 10);

  const auto expect_error = [](const std::string& data, const std::string& fragment) {
    CAPTURE(fragment);
    try {
      SentencePieceModel::parse(data, "bad.model");
      FAIL("parsed");
    } catch (const std::runtime_error& e) {
      const std::string msg = e.what();
      CAPTURE(msg);
      CHECK(msg.find("bad.model") != std::string::npos);
      CHECK(msg.find(fragment) != std::string::npos);
    }
  };
  expect_error("this is not a sentencepiece model", "end-group");
  expect_error("\x0E", "invalid wire type 6");
  expect_error("\x0F", "invalid wire type 7");
  expect_error("\x08\x01", "wire type varint, expected length-delimited");
  expect_error("\x0A\x05" "ab", "only 2 bytes left");
  expect_error("\x0A", "truncated varint");
  expect_error(std::string("\x78") + std::string(11, '\xFF'), "varint longer than 64 bits");
  expect_error(std::string("\x00\x01", 2), "invalid field number 0");
  expect_error(std::string("\x0A\x03\x15\x00\x00", 5), "truncated fixed32");
  expect_error("\xA3\x06\x08\x01", "unterminated group");
  expect_error("\x0A\x02\x18\x09", "unknown piece type 9");
  std::mt19937 rng(3);
  for (int i = 0; i < 300; ++i) {  // random bytes: parsed or refused, never anything else
    std::string junk(rng() % 64, '\0');
    for (auto& c : junk) c = static_cast<char>(rng() % 256);
    try {
      SentencePieceProcessor::from_bytes(junk, "junk");
    } catch (const std::runtime_error&) {
    }
  }
  CHECK_THROWS_WITH_AS(SentencePieceProcessor::load("/nonexistent/dir/x.model"),
                       doctest::Contains("/nonexistent/dir/x.model"), std::runtime_error);
}

TEST_CASE("unknown fields of every wire type are skipped") {
  using grpo::text::detail::WireWriter;
  const auto base = handmade_model().serialize();
  WireWriter extra;
  extra.varint_field(100, 123456789);
  extra.bytes_field(101, "ignored payload");
  extra.float_field(102, 1.5f);
  std::string bytes = base + extra.bytes();
  bytes += std::string("\xB1\x06", 2) + std::string(8, '\x7F');       // field 102, fixed64
  bytes += "\xBB\x06" "\x08\x01" "\x12\x01z" "\xBB\x06\xBC\x06" "\xBC\x06";  // group 103 holding a nested group
  // An unknown field inside a SentencePiece message, and inside the NormalizerSpec.
  WireWriter piece;
  piece.bytes_field(1, "zz");
  piece.float_field(2, -0.25f);
  piece.varint_field(77, 5);
  WireWriter more;
  more.bytes_field(1, piece.bytes());
  bytes += more.bytes();
  const auto spm = SentencePieceProcessor::from_bytes(bytes, "extended.model");
  CHECK(spm.size() == static_cast<int>(handmade_model().pieces.size()) + 1);
  CHECK(spm.id_to_piece(spm.size() - 1) == "zz");
  CHECK(spm.score(spm.size() - 1) == -0.25f);
  CHECK(spm.encode("ab") == std::vector<int>{7, 5});
}

TEST_CASE("vocabulary problems are refused, as libsentencepiece refuses them") {
  struct Case {
    const char* name;
    SentencePieceModel model;
    const char* fragment;
  };
  std::vector<Case> cases;
  {
    auto m = handmade_model();
    m.pieces[0].type = PieceType::kNormal;
    cases.push_back({"no_unk", m, "no piece of type UNKNOWN"});
  }
  {
    auto m = handmade_model();
    m.pieces.push_back({"ab", -1.0f, PieceType::kNormal});
    cases.push_back({"duplicate", m, "already defined"});
  }
  {
    auto m = handmade_model();
    m.pieces.push_back({"<0x41>", 0, PieceType::kByte});
    cases.push_back({"byte_without_fallback", m, "byte_fallback is false"});
  }
  {
    auto m = handmade_model();
    m.trainer_spec.byte_fallback = true;
    m.pieces.push_back({"<0x41>", 0, PieceType::kByte});
    cases.push_back({"missing_bytes", m, "no byte piece <0x00>"});
  }
  {
    auto m = handmade_model();
    m.pieces.push_back({"", -1.0f, PieceType::kNormal});
    cases.push_back({"empty_piece", m, "is empty"});
  }
  {
    auto m = handmade_model();
    m.pieces.push_back({"<unk>", 0, PieceType::kUnknown});
    cases.push_back({"two_unk", m, "already defined"});
  }
  const bool reference = have_reference();
  TempDir dir;
  for (const auto& c : cases) {
    CAPTURE(c.name);
    CHECK_THROWS_WITH_AS(SentencePieceProcessor::from_model(c.model, c.name),
                         doctest::Contains(c.fragment), std::runtime_error);
    if (!reference) continue;
    const auto path = (dir / (std::string(c.name) + ".model")).string();
    grpo::test::write_file(path, c.model.serialize());
    CHECK_THROWS_AS(ReferenceSentencePiece::load(path), std::runtime_error);
  }
}

TEST_CASE("a malformed precompiled charsmap is refused at load") {
  auto m = handmade_model();
  m.normalizer_spec.precompiled_charsmap = std::string("\x01\x02\x03", 3);
  CHECK_THROWS_WITH_AS(SentencePieceProcessor::from_model(m, "charsmap.model"),
                       doctest::Contains("charsmap.model: malformed precompiled_charsmap"), std::runtime_error);
  m.normalizer_spec.precompiled_charsmap = std::string("\xFF\x00\x00\x00" "abcd", 8);
  CHECK_THROWS_WITH_AS(SentencePieceProcessor::from_model(m, "charsmap.model"),
                       doctest::Contains("trie of 255 bytes"), std::runtime_error);
  // A one-unit trie that matches nothing behaves as no charsmap.
  m.normalizer_spec.precompiled_charsmap = std::string("\x04\x00\x00\x00\x00\x00\x00\x00\x00", 9);
  CHECK(SentencePieceProcessor::from_model(m, "charsmap.model").encode("ab") == std::vector<int>{7, 5});
}

TEST_CASE("models other than unigram are refused with a clear error") {
  if (!have_reference()) return;
  const auto& path = spm::trained_model("bpe");
  CHECK_THROWS_WITH_AS(SentencePieceProcessor::load(path),
                       doctest::Contains("model_type is bpe (2); only unigram models are supported"), std::runtime_error);
  CHECK(SentencePieceModel::read(path).trainer_spec.model_type == 2);
  CHECK_FALSE(ReferenceSentencePiece::load(path).encode("hello world").empty());  // libsentencepiece reads it
}

TEST_CASE("the trainer checks its options and reports libsentencepiece's errors") {
  using grpo::text::SentencePieceTrainerOptions;
  using grpo::text::train_sentencepiece;
  TempDir dir;
  SentencePieceTrainerOptions o;
  o.model_prefix = (dir / "m").string();
  o.vocab_size = 100;
  CHECK_THROWS_WITH_AS(train_sentencepiece(o), doctest::Contains("no input file"), std::invalid_argument);
  o.inputs = {(dir / "missing.txt").string()};
  CHECK_THROWS_WITH_AS(train_sentencepiece(o), doctest::Contains("missing.txt is not a readable file"),
                       std::invalid_argument);
  o.inputs = {spm::corpus_file()};
  o.bos_id = 0;
  CHECK_THROWS_WITH_AS(train_sentencepiece(o), doctest::Contains("bos_id and pad_id are both 0"), std::invalid_argument);
  o.bos_id = 1;
  o.user_defined_symbols = {"a,b"};
  CHECK_THROWS_WITH_AS(train_sentencepiece(o), doctest::Contains("contains a comma"), std::invalid_argument);
  o.user_defined_symbols.clear();
  o.vocab_size = 0;
  CHECK_THROWS_WITH_AS(train_sentencepiece(o), doctest::Contains("vocab_size must be positive"), std::invalid_argument);
  if (!have_reference()) return;
  o.vocab_size = 100;
  o.extra = {{"no_such_flag", "1"}};
  CHECK_THROWS_WITH_AS(train_sentencepiece(o), doctest::Contains("libsentencepiece failed"), std::runtime_error);
  o.extra.clear();
  const auto path = train_sentencepiece(o);
  CHECK(path == (dir / "m.model").string());
  CHECK(SentencePieceProcessor::load(path).size() > 50);
  // Training is deterministic: the same options give the same pieces and scores.
  o.model_prefix = (dir / "m2").string();
  const auto a = SentencePieceModel::read(path), b = SentencePieceModel::read(train_sentencepiece(o));
  REQUIRE(a.pieces.size() == b.pieces.size());
  for (std::size_t i = 0; i < a.pieces.size(); ++i) {
    CHECK(a.pieces[i].piece == b.pieces[i].piece);
    CHECK(a.pieces[i].score == b.pieces[i].score);
  }
}

TEST_CASE("the module is searched in $GRPO_SPM_MODULE, then the install path, then the build tree") {
  const char* original = std::getenv("GRPO_SPM_MODULE");
  const std::string saved = original ? original : "";
  ::setenv("GRPO_SPM_MODULE", "/opt/custom/libgrpo_spm.so", 1);
  const auto with_env = grpo::text::detail::spm_module_candidates();
  ::unsetenv("GRPO_SPM_MODULE");
  const auto without = grpo::text::detail::spm_module_candidates();
  if (original != nullptr) ::setenv("GRPO_SPM_MODULE", saved.c_str(), 1);
  REQUIRE(with_env.size() == without.size() + 1);
  CHECK(with_env.front() == "/opt/custom/libgrpo_spm.so");
  REQUIRE(without.size() == 2);
  CHECK(without[0].find("/grpo/libgrpo_spm.so") != std::string::npos);  // <libdir>/grpo/
  CHECK(without[1].find("libgrpo_spm.so") != std::string::npos);
  if (!have_reference()) return;
  CHECK(ReferenceSentencePiece::module_path().find("libgrpo_spm") != std::string::npos);
  CHECK_THROWS_WITH_AS(ReferenceSentencePiece::load("/nonexistent/x.model"), doctest::Contains("/nonexistent/x.model"),
                       std::runtime_error);
}
