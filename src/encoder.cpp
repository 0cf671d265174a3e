#include "grpo/encoder.hpp"

#include "grpo/io/safetensors.hpp"
#include "grpo/model/deberta.hpp"
#include "grpo/model/model_dir.hpp"
#include "grpo/runtime.hpp"
#include "grpo/text/tokenizer.hpp"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <chrono>
#include <optional>
#include <stdexcept>

namespace grpo {
namespace {

FloatTensor to_float_tensor(const at::Tensor& t) {
  auto c = t.detach().to(at::kCPU, at::kFloat).contiguous();
  FloatTensor out;
  out.shape = c.sizes().vec();
  out.values.assign(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
  return out;
}

}  // namespace

struct Encoder::Impl {
  EncoderInfo info;
  c10::Device device{c10::kCPU};
  model::DebertaModel model{nullptr};
  std::optional<text::DebertaTokenizer> tokenizer;
};

Encoder::Encoder(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Encoder::Encoder(Encoder&&) noexcept = default;
Encoder& Encoder::operator=(Encoder&&) noexcept = default;
Encoder::~Encoder() = default;

Encoder Encoder::load(const std::string& model_dir, const EncoderOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  check_device(options.device);
  set_num_threads(options.num_threads);

  auto impl = std::make_unique<Impl>();
  const auto files = model::resolve_model_directory(model_dir);
  auto& info = impl->info;
  info.model_dir = model_dir;
  info.config = model::load_deberta_config(files.config_path);
  info.device = options.device;
  info.num_threads = num_threads();

  impl->model = model::DebertaModel(info.config);
  const auto report = model::load_encoder_weights(*impl->model, io::SafetensorsFile::open(files.weights_path));
  info.weights_dtype = report.source_dtype;
  info.ignored_keys = report.ignored;
  info.unexpected_keys = report.unexpected;
  for (const auto& p : impl->model->parameters()) info.parameter_count += p.numel();
  impl->model->eval();
  impl->device = c10::Device(options.device);
  impl->model->to(impl->device);

  if (files.tokenizer_path) {
    text::DebertaTokenizerOptions topts;
    topts.max_length = options.max_length;
    impl->tokenizer.emplace(text::DebertaTokenizer::load(*files.tokenizer_path, topts));
    info.has_tokenizer = true;
  }
  info.load_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return Encoder(std::move(impl));
}

const EncoderInfo& Encoder::info() const { return impl_->info; }

text::TokenBatch Encoder::tokenize(const std::vector<std::string>& texts) const {
  if (!impl_->tokenizer)
    throw std::runtime_error("model directory " + impl_->info.model_dir + " has no spm.model: cannot tokenize text");
  return impl_->tokenizer->batch(texts);
}

EncoderOutput Encoder::encode(const text::TokenBatch& batch) const {
  batch.validate();
  if (batch.batch == 0 || batch.length == 0) throw std::invalid_argument("encode: empty token batch");
  const auto vocab = impl_->info.config.vocab_size;
  for (auto id : batch.input_ids)
    if (id < 0 || id >= vocab)
      throw std::invalid_argument("encode: token id " + std::to_string(id) + " is outside the vocabulary of " +
                                  std::to_string(vocab));
  const auto opts = at::TensorOptions().dtype(at::kLong);
  auto ids = at::from_blob(const_cast<std::int64_t*>(batch.input_ids.data()), {batch.batch, batch.length}, opts)
                 .to(impl_->device);
  auto mask = at::from_blob(const_cast<std::int64_t*>(batch.attention_mask.data()), {batch.batch, batch.length}, opts)
                  .to(impl_->device);
  if (impl_->device.is_cpu()) {  // from_blob does not own the caller's memory
    ids = ids.clone();
    mask = mask.clone();
  }

  torch::NoGradGuard no_grad;
  auto out = impl_->model->forward(ids, mask);
  EncoderOutput result;
  for (const auto& h : out.hidden_states) result.hidden_states.push_back(to_float_tensor(h));
  result.last_hidden_state = result.hidden_states.back();
  result.mean_pooled = to_float_tensor(model::mean_pool(out.last_hidden_state, mask));
  return result;
}

std::vector<std::vector<float>> Encoder::embed(const std::vector<std::string>& texts) const {
  const auto out = encode(tokenize(texts));
  const auto H = out.mean_pooled.shape.at(1);
  std::vector<std::vector<float>> rows;
  for (std::int64_t b = 0; b < out.mean_pooled.shape.at(0); ++b)
    rows.emplace_back(out.mean_pooled.values.begin() + b * H, out.mean_pooled.values.begin() + (b + 1) * H);
  return rows;
}

}  // namespace grpo
