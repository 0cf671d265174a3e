// grpo info: what a model directory holds and how long it takes to load.

#include "commands.hpp"

#include <grpo/encoder.hpp>

#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

namespace grpo::apps {
namespace {

struct InfoArgs {
  std::string model_dir;
  std::string device = "cpu";
  int threads = 0;
  bool json = false;
};

void run_info(const InfoArgs& args) {
  EncoderOptions options;
  options.device = args.device;
  options.num_threads = args.threads;
  const auto encoder = Encoder::load(args.model_dir, options);
  const auto& info = encoder.info();
  if (args.json) {
    nlohmann::json j;
    j["model_dir"] = info.model_dir;
    j["config"] = nlohmann::json::parse(info.config.to_json());
    j["parameter_count"] = info.parameter_count;
    j["load_seconds"] = info.load_seconds;
    j["device"] = info.device;
    j["threads"] = info.num_threads;
    j["weights_dtype"] = info.weights_dtype;
    j["tokenizer"] = info.has_tokenizer;
    j["ignored_keys"] = info.ignored_keys;
    j["unexpected_keys"] = info.unexpected_keys;
    std::cout << j.dump(2) << "\n";
    return;
  }
  const auto& c = info.config;
  std::cout << "model        " << info.model_dir << "\n"
            << "architecture DeBERTa-v2/v3 encoder: " << c.num_hidden_layers << " layers, hidden " << c.hidden_size
            << ", " << c.num_attention_heads << " heads of " << c.head_dim() << ", intermediate "
            << c.intermediate_size << ", vocabulary " << c.vocab_size << "\n"
            << "attention    " << (c.relative_attention ? "relative" : "absolute") << ", pos_att_type "
            << (c.p2c ? "p2c " : "") << (c.c2p ? "c2p" : "") << ", position buckets " << c.position_buckets
            << ", span " << c.attention_span() << ", share_att_key " << std::boolalpha << c.share_att_key << "\n"
            << "parameters   " << info.parameter_count << " (weights stored as " << info.weights_dtype << ")\n"
            << "tokenizer    " << (info.has_tokenizer ? "spm.model" : "none (token ids only)") << "\n"
            << "device       " << info.device << ", " << info.num_threads << " thread(s)\n"
            << "load time    " << std::fixed << std::setprecision(3) << info.load_seconds << " s\n";
  if (!info.ignored_keys.empty())
    std::cout << "ignored      " << info.ignored_keys.size() << " known-unused checkpoint key(s)\n";
  for (const auto& k : info.unexpected_keys) std::cout << "unexpected   " << k << "\n";
}

}  // namespace

void add_info_command(CLI::App& app) {
  auto args = std::make_shared<InfoArgs>();
  auto* cmd = app.add_subcommand("info", "Print a model directory's configuration, parameter count and load time");
  cmd->add_option("--model", args->model_dir, "Model directory (config.json, model.safetensors)")->required();
  cmd->add_option("--device", args->device, "cpu, cuda or cuda:N")->capture_default_str();
  cmd->add_option("--threads", args->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer())->capture_default_str();
  cmd->add_flag("--json", args->json, "Print JSON instead of text");
  cmd->callback([args] { run_info(*args); });
}

}  // namespace grpo::apps
