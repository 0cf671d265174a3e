// Built against an installed grpo: trains a tokenizer, loads the parity fixture model through the
// torch-free facade, tokenizes and encodes a sentence, and checks the fixture's reference output.
// Usage: consumer FIXTURE_DIR WORK_DIR

#include <grpo/encoder.hpp>
#include <grpo/io/safetensors.hpp>
#include <grpo/io/token_batch_json.hpp>
#include <grpo/text/tokenizer.hpp>
#include <grpo/text/trainer.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: consumer FIXTURE_DIR WORK_DIR\n";
    return 2;
  }
  namespace fs = std::filesystem;
  const fs::path fixture = argv[1], work = argv[2];
  try {
    fs::create_directories(work / "model");
    for (const char* f : {"config.json", "model.safetensors"})
      fs::copy_file(fixture / f, work / "model" / f, fs::copy_options::overwrite_existing);

    // A tokenizer small enough for the fixture's 300-token vocabulary.
    {
      std::ofstream corpus(work / "corpus.txt");
      const char* words[] = {"robot", "likes", "blocks", "red", "ball", "cat", "happy", "sad", "play", "draw"};
      for (int i = 0; i < 300; ++i)
        corpus << "HUMAN: do you " << words[i % 10] << " " << words[(i * 7) % 10] << "? ROBOT: " << words[(i * 3) % 10]
               << " yes!\n";
    }
    grpo::text::SentencePieceTrainerOptions train;
    train.inputs = {(work / "corpus.txt").string()};
    train.model_prefix = (work / "spm").string();
    train.vocab_size = 120;
    grpo::text::train_sentencepiece(train);
    fs::copy_file(work / "spm.model", work / "model" / "spm.model", fs::copy_options::overwrite_existing);

    const auto encoder = grpo::Encoder::load((work / "model").string());
    const auto batch = encoder.tokenize({grpo::text::format_turn("Do you like the red ball?", "Ball! Happy!")});
    std::cout << "tokenized " << batch.length << " tokens:";
    for (auto id : batch.input_ids) std::cout << " " << id;
    std::cout << "\n";
    const auto out = encoder.encode(batch);
    if (out.mean_pooled.shape != std::vector<std::int64_t>{1, encoder.info().config.hidden_size}) {
      std::cerr << "unexpected output shape\n";
      return 1;
    }

    // Parity through the installed library.
    const auto fixture_out = encoder.encode(grpo::io::read_token_batch_json((fixture / "inputs.json").string()));
    const auto expected = grpo::io::SafetensorsFile::open((fixture / "expected.safetensors").string());
    const auto& info = expected.tensor("mean_pooled");
    const auto* ref = reinterpret_cast<const float*>(expected.data(info));
    double worst = 0;
    for (std::size_t i = 0; i < fixture_out.mean_pooled.values.size(); ++i)
      worst = std::max(worst, static_cast<double>(std::fabs(fixture_out.mean_pooled.values[i] - ref[i])));
    std::cout << "mean_pooled max |diff| vs Hugging Face: " << worst << "\n";
    if (worst > 1e-5) return 1;
  } catch (const std::exception& e) {
    std::cerr << "consumer: error: " << e.what() << "\n";
    return 1;
  }
  std::cout << "consumer OK\n";
  return 0;
}
