#include "grpo/text/trainer.hpp"

#include <filesystem>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include "text/spm_library.hpp"

namespace grpo::text {
namespace {

const char* model_type_flag(SentencePieceModelType t) {
  switch (t) {
    case SentencePieceModelType::kUnigram: return "unigram";
    case SentencePieceModelType::kBpe: return "bpe";
    case SentencePieceModelType::kWord: return "word";
    case SentencePieceModelType::kChar: return "char";
  }
  throw std::invalid_argument("SentencePieceTrainerOptions: unknown model_type " + std::to_string(static_cast<int>(t)));
}

std::string join_checked(const std::vector<std::string>& items, const char* what) {
  std::string out;
  for (const auto& s : items) {
    if (s.find(',') != std::string::npos)
      throw std::invalid_argument(std::string("SentencePieceTrainerOptions: ") + what + " '" + s +
                                  "' contains a comma, which spm_train uses as the list separator");
    if (s.empty()) throw std::invalid_argument(std::string("SentencePieceTrainerOptions: empty entry in ") + what);
    if (!out.empty()) out += ',';
    out += s;
  }
  return out;
}

std::string to_flag(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

}  // namespace

std::vector<std::pair<std::string, std::string>> sentencepiece_trainer_flags(const SentencePieceTrainerOptions& o) {
  std::vector<std::pair<std::string, std::string>> f;
  const auto b = [](bool v) { return std::string(v ? "true" : "false"); };
  f.emplace_back("input", join_checked(o.inputs, "input path"));
  f.emplace_back("model_prefix", o.model_prefix);
  f.emplace_back("vocab_size", std::to_string(o.vocab_size));
  f.emplace_back("model_type", model_type_flag(o.model_type));
  f.emplace_back("character_coverage", to_flag(o.character_coverage));
  f.emplace_back("hard_vocab_limit", b(o.hard_vocab_limit));
  f.emplace_back("byte_fallback", b(o.byte_fallback));
  f.emplace_back("split_digits", b(o.split_digits));
  f.emplace_back("treat_whitespace_as_suffix", b(o.treat_whitespace_as_suffix));
  if (!o.user_defined_symbols.empty())
    f.emplace_back("user_defined_symbols", join_checked(o.user_defined_symbols, "user-defined symbol"));
  if (!o.control_symbols.empty()) f.emplace_back("control_symbols", join_checked(o.control_symbols, "control symbol"));
  f.emplace_back("normalization_rule_name", o.normalization_rule_name);
  f.emplace_back("add_dummy_prefix", b(o.add_dummy_prefix));
  f.emplace_back("remove_extra_whitespaces", b(o.remove_extra_whitespaces));
  f.emplace_back("max_sentencepiece_length", std::to_string(o.max_sentencepiece_length));
  f.emplace_back("num_threads", std::to_string(o.num_threads));
  f.emplace_back("pad_id", std::to_string(o.pad_id));
  f.emplace_back("pad_piece", o.pad_piece);
  f.emplace_back("bos_id", std::to_string(o.bos_id));
  f.emplace_back("bos_piece", o.bos_piece);
  f.emplace_back("eos_id", std::to_string(o.eos_id));
  f.emplace_back("eos_piece", o.eos_piece);
  f.emplace_back("unk_id", std::to_string(o.unk_id));
  f.emplace_back("unk_piece", o.unk_piece);
  if (o.quiet) f.emplace_back("minloglevel", "1");
  for (const auto& [k, v] : o.extra) {
    bool replaced = false;
    for (auto& kv : f)
      if (kv.first == k) {
        kv.second = v;
        replaced = true;
      }
    if (!replaced) f.emplace_back(k, v);
  }
  return f;
}

std::string train_sentencepiece(const SentencePieceTrainerOptions& options) {
  const std::string ctx = "train_sentencepiece(model_prefix=" + options.model_prefix + "): ";
  if (options.inputs.empty()) throw std::invalid_argument(ctx + "no input file");
  for (const auto& in : options.inputs) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(in, ec))
      throw std::invalid_argument(ctx + "input " + in + " is not a readable file");
    if (std::filesystem::file_size(in, ec) == 0) throw std::invalid_argument(ctx + "input " + in + " is empty");
  }
  if (options.model_prefix.empty()) throw std::invalid_argument(ctx + "model_prefix is empty");
  if (options.vocab_size < 1)
    throw std::invalid_argument(ctx + "vocab_size must be positive, got " + std::to_string(options.vocab_size));
  if (options.unk_id < 0) throw std::invalid_argument(ctx + "unk_id must be set (got " + std::to_string(options.unk_id) + ")");
  if (!(options.character_coverage > 0.0 && options.character_coverage <= 1.0))
    throw std::invalid_argument(ctx + "character_coverage must be in (0, 1], got " + to_flag(options.character_coverage));
  if (options.num_threads < 1)
    throw std::invalid_argument(ctx + "num_threads must be positive, got " + std::to_string(options.num_threads));
  {
    std::map<int, std::string> ids;
    for (const auto& [id, name] : {std::pair<int, const char*>{options.pad_id, "pad_id"}, {options.bos_id, "bos_id"},
                                   {options.eos_id, "eos_id"}, {options.unk_id, "unk_id"}}) {
      if (id < -1) throw std::invalid_argument(ctx + name + " must be >= -1, got " + std::to_string(id));
      if (id == -1) continue;
      if (!ids.emplace(id, name).second)
        throw std::invalid_argument(ctx + name + " and " + ids[id] + " are both " + std::to_string(id));
    }
  }
  const auto parent = std::filesystem::path(options.model_prefix).parent_path();
  if (!parent.empty() && !std::filesystem::is_directory(parent))
    throw std::invalid_argument(ctx + "output directory " + parent.string() + " does not exist");

  const auto flags = sentencepiece_trainer_flags(options);
  std::vector<const char*> keys, values;
  for (const auto& [k, v] : flags) {
    keys.push_back(k.c_str());
    values.push_back(v.c_str());
  }

  const auto& lib = detail::SpmLibrary::get();
  static std::mutex mutex;  // SentencePieceTrainer keeps global state (seed, log level)
  std::string error(detail::kSpmErrorCapacity, '\0');
  int rc;
  {
    std::lock_guard<std::mutex> lock(mutex);
    rc = lib.train_kwargs(keys.data(), values.data(), keys.size(), 1, options.random_seed, error.data(), error.size());
  }
  if (rc != GRPO_SPM_OK) throw std::runtime_error(ctx + "libsentencepiece failed: " + error.c_str());
  const std::string model_path = options.model_prefix + ".model";
  if (!std::filesystem::is_regular_file(model_path))
    throw std::runtime_error(ctx + "libsentencepiece reported success but wrote no " + model_path);
  return model_path;
}

}  // namespace grpo::text
