#pragma once
// Private to the trainers: a SentencePiece tokenizer trained on the texts a run trains on, for an
// encoder that has none (SFT from scratch, pretraining). Its files (DIR/tokenizer-corpus.txt,
// DIR/tokenizer.model, DIR/tokenizer.vocab) live as long as the object, which removes them whether
// the run succeeds or not; the run copies model_path() where it belongs.

#include "grpo/text/trainer.hpp"

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace grpo::train::detail {

class ScratchTokenizer {
 public:
  ScratchTokenizer(const std::vector<std::string>& texts, const std::filesystem::path& dir, int vocab_size)
      : dir_(dir) {
    const auto corpus = (dir / "tokenizer-corpus.txt").string();
    {
      std::ofstream f(corpus);
      for (const auto& t : texts) f << t << "\n";
      if (!f) throw std::runtime_error("cannot write " + corpus);
    }
    text::SentencePieceTrainerOptions t;
    t.inputs = {corpus};
    t.model_prefix = (dir / "tokenizer").string();
    t.vocab_size = vocab_size;
    model_path_ = text::train_sentencepiece(t);
  }
  ~ScratchTokenizer() {
    std::error_code ec;
    for (const char* f : {"tokenizer-corpus.txt", "tokenizer.model", "tokenizer.vocab"}) std::filesystem::remove(dir_ / f, ec);
  }
  ScratchTokenizer(const ScratchTokenizer&) = delete;
  ScratchTokenizer& operator=(const ScratchTokenizer&) = delete;

  const std::string& model_path() const { return model_path_; }

 private:
  std::filesystem::path dir_;
  std::string model_path_;
};

}  // namespace grpo::train::detail
