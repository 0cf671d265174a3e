// grpo encode: run the encoder on token ids and write every hidden state (parity checks).

#include "commands.hpp"

#include <grpo/encoder.hpp>
#include <grpo/io/safetensors.hpp>
#include <grpo/io/token_batch_json.hpp>

#include <iostream>
#include <memory>

namespace grpo::apps {
namespace {

struct EncodeArgs {
  std::string model_dir;
  std::string inputs;
  std::string output;
  std::string device = "cpu";
  int threads = 0;
};

void run_encode(const EncodeArgs& args) {
  EncoderOptions options;
  options.device = args.device;
  options.num_threads = args.threads;
  const auto encoder = Encoder::load(args.model_dir, options);
  const auto batch = io::read_token_batch_json(args.inputs);
  const auto out = encoder.encode(batch);

  std::vector<io::TensorData> tensors;
  auto add = [&](const std::string& name, const FloatTensor& t) {
    tensors.push_back({name, io::DType::F32, t.shape, t.values.data(), t.values.size() * sizeof(float)});
  };
  for (std::size_t k = 0; k < out.hidden_states.size(); ++k) add("hidden_states." + std::to_string(k), out.hidden_states[k]);
  add("last_hidden_state", out.last_hidden_state);
  add("mean_pooled", out.mean_pooled);
  io::write_safetensors(args.output, tensors);
  std::cout << "wrote " << tensors.size() << " tensors for a [" << batch.batch << ", " << batch.length
            << "] batch to " << args.output << "\n";
}

}  // namespace

void add_encode_command(CLI::App& app) {
  auto args = std::make_shared<EncodeArgs>();
  auto* cmd = app.add_subcommand("encode", "Run the encoder on token ids; write hidden_states.0..N, "
                                           "last_hidden_state and mean_pooled (F32 safetensors)");
  cmd->add_option("--model", args->model_dir, "Model directory (config.json, model.safetensors)")->required();
  cmd->add_option("--inputs", args->inputs, "JSON with input_ids [B, L] and optional attention_mask [B, L]")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--output", args->output, "Output .safetensors file")->required();
  cmd->add_option("--device", args->device, "cpu, cuda or cuda:N")->capture_default_str();
  cmd->add_option("--threads", args->threads, "libtorch threads (0 = OMP_NUM_THREADS, else one per core)")->check(non_negative_integer())->capture_default_str();
  cmd->callback([args] { run_encode(*args); });
}

}  // namespace grpo::apps
