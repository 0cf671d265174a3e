#include "grpo/train/pretrain.hpp"

#include "grpo/io/tensor_io.hpp"
#include "grpo/model/deberta.hpp"
#include "grpo/train/presets.hpp"
#include "grpo/train/sft_run.hpp"
#include "detail/fnv1a.hpp"
#include "io/file_util.hpp"
#include "train/batching.hpp"
#include "train/scratch_tokenizer.hpp"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/functional/embedding.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adamw.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <numeric>
#include <optional>

namespace grpo::train {

at::Tensor choose_masked_positions(const at::Tensor& ids, const at::Tensor& attention_mask,
                                   const std::vector<std::int64_t>& special_ids, double probability,
                                   at::Generator& generator) {
  if (ids.dim() != 2 || attention_mask.sizes() != ids.sizes())
    throw std::invalid_argument("choose_masked_positions: ids and attention_mask must both be [B, L]");
  if (!(probability > 0 && probability < 1))
    throw std::invalid_argument("mask probability must be in (0, 1), got " + std::to_string(probability));
  auto maskable = attention_mask.to(at::kBool);
  for (const auto id : special_ids) maskable = maskable & ids.ne(id);
  auto draw = at::empty(ids.sizes(), at::kFloat).uniform_(0.0, 1.0, generator);
  auto masked = (draw < probability) & maskable;
  // Rows the draw missed: their maskable position with the largest draw.
  const auto missed = masked.any(1).logical_not() & maskable.any(1);
  if (missed.any().item<bool>()) {
    const auto best = draw.masked_fill(maskable.logical_not(), -1.0).argmax(1);  // [B]
    auto pick = at::zeros_like(masked);
    pick.scatter_(1, best.unsqueeze(1), true);
    masked = masked | (pick & missed.unsqueeze(1));
  }
  return masked;
}

at::Tensor replaced_token_loss(const at::Tensor& logits, const at::Tensor& replaced, const at::Tensor& attention_mask) {
  if (logits.sizes() != replaced.sizes() || logits.sizes() != attention_mask.sizes())
    throw std::invalid_argument("replaced_token_loss: logits, replaced and attention_mask must have one shape");
  const auto weight = attention_mask.to(logits.scalar_type());
  const auto per_token = at::binary_cross_entropy_with_logits(logits, replaced.to(logits.scalar_type()), {}, {},
                                                              at::Reduction::None);
  return (per_token * weight).sum() / weight.sum().clamp_min(1.0);
}

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

// The masked-LM head of Hugging Face's DebertaV2ForMaskedLM (lm_predictions.lm_head.*): dense, gelu,
// LayerNorm, then the word-embedding table (tied) plus a bias.
class MaskedLmHeadImpl : public torch::nn::Module {
 public:
  MaskedLmHeadImpl(std::int64_t hidden, std::int64_t vocab, double eps) {
    dense = register_module("dense", torch::nn::Linear(hidden, hidden));
    LayerNorm = register_module("LayerNorm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({hidden}).eps(eps)));
    bias = register_parameter("bias", at::zeros({vocab}));
  }
  // hidden [N, H], table [V, H] -> logits [N, V]
  at::Tensor forward(const at::Tensor& hidden, const at::Tensor& table) {
    return at::linear(LayerNorm(at::gelu(dense(hidden))), table, bias);
  }
  torch::nn::Linear dense{nullptr};
  torch::nn::LayerNorm LayerNorm{nullptr};
  at::Tensor bias;
};
TORCH_MODULE(MaskedLmHead);

// DeBERTa-v3's replaced-token-detection head: dense, gelu, LayerNorm, one logit per token.
class ReplacedTokenHeadImpl : public torch::nn::Module {
 public:
  ReplacedTokenHeadImpl(std::int64_t hidden, double eps) {
    dense = register_module("dense", torch::nn::Linear(hidden, hidden));
    LayerNorm = register_module("LayerNorm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({hidden}).eps(eps)));
    classifier = register_module("classifier", torch::nn::Linear(hidden, 1));
  }
  // hidden [B, L, H] -> logits [B, L]
  at::Tensor forward(const at::Tensor& hidden) { return classifier(LayerNorm(at::gelu(dense(hidden)))).squeeze(-1); }
  torch::nn::Linear dense{nullptr};
  torch::nn::LayerNorm LayerNorm{nullptr};
  torch::nn::Linear classifier{nullptr};
};
TORCH_MODULE(ReplacedTokenHead);

// Everything pretraining trains, with the names its files use.
struct Networks : torch::nn::Module {
  Networks(const model::DebertaConfig& encoder, const model::DebertaConfig& generator, bool rtd) {
    const auto V = encoder.vocab_size, H = encoder.hidden_size;
    if (rtd) {
      this->generator = register_module("generator", model::DebertaModel(generator));
      lm_head = register_module("lm_head", MaskedLmHead(H, V, generator.layer_norm_eps));
      this->encoder = register_module("encoder", model::DebertaModel(encoder));
      rtd_head = register_module("rtd_head", ReplacedTokenHead(H, encoder.layer_norm_eps));
      embedding_delta = register_parameter("embedding_delta", at::zeros({V, H}));
    } else {
      this->encoder = register_module("encoder", model::DebertaModel(encoder));
      lm_head = register_module("lm_head", MaskedLmHead(H, V, encoder.layer_norm_eps));
    }
  }
  bool rtd() const { return !generator.is_empty(); }
  // The model whose masked-LM predictions are trained: the generator (rtd) or the encoder (mlm).
  model::DebertaModel& lm_model() { return rtd() ? generator : encoder; }

  model::DebertaModel generator{nullptr};
  MaskedLmHead lm_head{nullptr};
  model::DebertaModel encoder{nullptr};
  ReplacedTokenHead rtd_head{nullptr};
  at::Tensor embedding_delta;
};

struct StepLosses {
  at::Tensor mlm, rtd;                  // scalars (rtd undefined for mlm)
  double mlm_correct = 0, masked = 0;   // generator argmax == original, over masked tokens
  double rtd_correct = 0, tokens = 0;   // discriminator right, over real tokens
  double replaced = 0;                  // tokens the samples changed
};

// One forward pass of the objective on a batch.
StepLosses compute_losses(Networks& nets, const at::Tensor& ids, const at::Tensor& mask, const text::DebertaTokenizer& tok,
                          double mask_probability, at::Generator& gen, bool with_stats) {
  StepLosses out;
  const auto masked = choose_masked_positions(ids, mask, {tok.cls_id(), tok.sep_id(), tok.pad_id()}, mask_probability, gen);
  const auto lm_input = ids.masked_fill(masked, tok.mask_id());
  auto& lm = nets.lm_model();
  const auto hidden = lm->forward(lm_input, mask).last_hidden_state;  // [B, L, H]
  const auto table = lm->embeddings->word_embeddings->weight;        // [V, H]
  const auto logits = nets.lm_head(hidden.index({masked}), table);  // [N, V]
  const auto targets = ids.index({masked});
  out.mlm = at::cross_entropy_loss(logits, targets);
  if (with_stats) {
    out.masked = static_cast<double>(targets.numel());
    out.mlm_correct = logits.argmax(-1).eq(targets).sum().item<double>();
  }
  if (!nets.rtd()) return out;

  at::Tensor corrupted;
  {
    torch::NoGradGuard no_grad;
    const auto sampled = at::multinomial(at::softmax(logits.detach(), -1), 1, /*replacement=*/true, gen).squeeze(1);
    corrupted = ids.clone();
    corrupted.index_put_({masked}, sampled);
  }
  const auto replaced = corrupted.ne(ids);
  // GDES: the discriminator's table is sg(E_G) + E_delta.
  const auto shared = table.detach() + nets.embedding_delta;
  const auto vectors = torch::nn::functional::embedding(corrupted, shared);
  const auto rtd_logits = nets.rtd_head(nets.encoder->forward_word_vectors(vectors, mask).last_hidden_state);
  out.rtd = replaced_token_loss(rtd_logits, replaced, mask);
  if (with_stats) {
    const auto real = mask.to(at::kBool);
    out.tokens = real.sum().item<double>();
    out.rtd_correct = (rtd_logits.gt(0).eq(replaced) & real).sum().item<double>();
    out.replaced = (replaced & real).sum().item<double>();
  }
  return out;
}

// The texts of a corpus file: its lines (a final CR dropped), blank ones skipped.
std::vector<std::string> corpus_lines(const std::string& bytes, const std::string& path) {
  std::vector<std::string> lines;
  std::size_t number = 0;
  for (std::size_t begin = 0; begin < bytes.size();) {
    ++number;
    const auto end = std::min(bytes.find('\n', begin), bytes.size());
    std::string line = bytes.substr(begin, end - begin);
    begin = end + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    if (line.find('\0') != std::string::npos)
      throw std::runtime_error(path + ":" + std::to_string(number) + ": a NUL byte (not a text file?)");
    lines.push_back(std::move(line));
  }
  return lines;
}

void validate(const PretrainOptions& o) {
  if (o.corpus.empty() && o.synthetic_dir.empty()) throw std::invalid_argument("pretrain: no corpus file and no synthetic data");
  if (o.out_dir.empty()) throw std::invalid_argument("pretrain: no output directory");
  if (o.objective != "rtd" && o.objective != "mlm")
    throw std::invalid_argument("pretrain: unknown objective '" + o.objective + "' (rtd, mlm)");
  if (o.steps <= 0 || o.batch_size <= 0) throw std::invalid_argument("pretrain: steps and batch size must be positive");
  if (o.max_length < 3) throw std::invalid_argument("pretrain: max length must be at least 3");
  if (!(o.learning_rate > 0)) throw std::invalid_argument("pretrain: the learning rate must be positive");
  if (!(o.mask_probability > 0 && o.mask_probability < 1))
    throw std::invalid_argument("pretrain: the mask probability must be in (0, 1)");
  if (o.tokenizer_vocab < 16) throw std::invalid_argument("pretrain: the tokenizer vocabulary must be at least 16");
  if (o.held_out_every < 2) throw std::invalid_argument("pretrain: held_out_every must be at least 2");
  if (o.rtd_weight < 0) throw std::invalid_argument("pretrain: the RTD weight must not be negative");
  if (o.stop_after && *o.stop_after <= 0) throw std::invalid_argument("pretrain: stop_after must be positive");
}

json point_json(const PretrainPoint& p) {
  json j = {{"step", p.step}, {"seconds", p.seconds}, {"train_mlm_loss", p.train_mlm_loss}};
  if (p.train_rtd_loss > 0) j["train_rtd_loss"] = p.train_rtd_loss;
  if (p.held_out_mlm_loss) j["held_out_mlm_loss"] = *p.held_out_mlm_loss;
  if (p.held_out_mlm_accuracy) j["held_out_mlm_accuracy"] = *p.held_out_mlm_accuracy;
  if (p.held_out_rtd_loss) j["held_out_rtd_loss"] = *p.held_out_rtd_loss;
  if (p.held_out_rtd_accuracy) j["held_out_rtd_accuracy"] = *p.held_out_rtd_accuracy;
  if (p.held_out_replaced) j["held_out_replaced"] = *p.held_out_replaced;
  return j;
}

}  // namespace

PretrainResult run_pretrain(const PretrainOptions& options, const std::function<void(const PretrainProgress&)>& on_progress) {
  validate(options);
  const auto start = Clock::now();
  const Preset shape = preset(options.preset);
  const bool rtd = options.objective == "rtd";
  const fs::path out(options.out_dir);
  fs::create_directories(out);

  // Texts: every held_out_every-th corpus line is held out; the synthetic turns all train.
  PretrainResult result;
  std::vector<std::string> train_texts, held_out;
  json corpus_json = json::array();
  for (const auto& path : options.corpus) {
    const auto bytes = io::read_text_file(path);
    auto lines = corpus_lines(bytes, path);
    if (lines.empty()) throw std::runtime_error("pretraining corpus " + path + " has no text");
    for (std::size_t i = 0; i < lines.size(); ++i)
      ((i + 1) % static_cast<std::size_t>(options.held_out_every) == 0 ? held_out : train_texts).push_back(std::move(lines[i]));
    grpo::detail::Fnv1a hash;
    hash.add(bytes);
    corpus_json.push_back({{"path", path}, {"texts", lines.size()}, {"fnv1a64", hash.hex()}});
  }
  if (!options.synthetic_dir.empty()) {
    const auto labels = data_labels(options.synthetic_dir);
    for (const auto& r : read_splits(options.synthetic_dir, {"sft", "grpo"}, labels)) {
      train_texts.push_back(data::format_text(r));
      ++result.synthetic_texts;
    }
  }
  if (train_texts.empty()) throw std::invalid_argument("pretrain: no training text");
  result.train_texts = train_texts.size();
  result.held_out_texts = held_out.size();

  // Tokenizer: the given one, or one trained on the training texts (held-out lines excluded).
  std::optional<detail::ScratchTokenizer> scratch;
  const std::string spm_path = !options.tokenizer.empty()
                                   ? options.tokenizer
                                   : scratch.emplace(train_texts, out, options.tokenizer_vocab).model_path();
  text::DebertaTokenizerOptions topts;
  topts.max_length = options.max_length;
  const auto tok = text::DebertaTokenizer::load(spm_path, topts);

  std::vector<std::vector<std::int64_t>> rows, held_rows;
  rows.reserve(train_texts.size());
  for (const auto& text : train_texts) rows.push_back(tok.encode(text));
  for (const auto& text : held_out) held_rows.push_back(tok.encode(text));
  train_texts.clear();
  train_texts.shrink_to_fit();

  auto encoder_config = shape.encoder;
  encoder_config.vocab_size = tok.vocab_size();
  if (encoder_config.embedding_dim() != encoder_config.hidden_size)
    throw std::invalid_argument("pretrain: the preset's embedding size must equal its hidden size");
  auto generator_config = encoder_config;
  generator_config.num_hidden_layers =
      options.generator_layers > 0 ? options.generator_layers : std::max<std::int64_t>(1, encoder_config.num_hidden_layers / 2);

  at::Generator gen = at::make_generator<at::CPUGeneratorImpl>(options.seed);
  torch::manual_seed(options.seed);  // dropout
  Networks nets(encoder_config, generator_config, rtd);
  model::init_deberta_weights(nets, encoder_config.initializer_range, gen, tok.pad_id());
  if (rtd) {
    torch::NoGradGuard no_grad;
    nets.embedding_delta.zero_();
    // GDES: the encoder reads sg(E_G) + E_delta; its own table is written only when saving.
    nets.encoder->embeddings->word_embeddings->weight.set_requires_grad(false);
  }
  std::vector<at::Tensor> params;
  for (auto& p : nets.parameters())
    if (p.requires_grad()) params.push_back(p);
  torch::optim::AdamW optimizer(params, torch::optim::AdamWOptions(options.learning_rate)
                                            .betas({0.9, 0.98})
                                            .eps(1e-6)
                                            .weight_decay(options.weight_decay));

  const auto warmup = static_cast<std::int64_t>(options.warmup_fraction * static_cast<double>(options.steps));
  const auto lr_at = [&](std::int64_t step) {  // step counts from 0
    if (warmup > 0 && step < warmup) return options.learning_rate * static_cast<double>(step + 1) / static_cast<double>(warmup);
    const double left = static_cast<double>(options.steps - step) / static_cast<double>(std::max<std::int64_t>(1, options.steps - warmup));
    return options.learning_rate * std::clamp(left, 0.0, 1.0);
  };

  const auto evaluate_held_out = [&](PretrainPoint& point) {
    if (held_rows.empty()) return;
    nets.eval();
    torch::NoGradGuard no_grad;
    at::Generator eval_gen = at::make_generator<at::CPUGeneratorImpl>(options.seed + 1);  // the same masks every time
    double mlm = 0, rtd_loss = 0, batches = 0, mlm_correct = 0, masked = 0, rtd_correct = 0, tokens = 0, replaced = 0;
    std::vector<std::size_t> idx(held_rows.size());
    std::iota(idx.begin(), idx.end(), 0);
    const std::size_t B = static_cast<std::size_t>(options.batch_size);
    for (std::size_t s = 0; s < idx.size(); s += B) {
      const auto n = std::min(B, idx.size() - s);
      auto [ids, mask] = detail::pad_rows(held_rows, idx.data() + s, n, tok.pad_id(), at::kCPU);
      const auto l = compute_losses(nets, ids, mask, tok, options.mask_probability, eval_gen, true);
      mlm += l.mlm.item<double>();
      if (l.rtd.defined()) rtd_loss += l.rtd.item<double>();
      batches += 1;
      mlm_correct += l.mlm_correct;
      masked += l.masked;
      rtd_correct += l.rtd_correct;
      tokens += l.tokens;
      replaced += l.replaced;
    }
    point.held_out_mlm_loss = mlm / batches;
    point.held_out_mlm_accuracy = mlm_correct / std::max(1.0, masked);
    if (rtd) {
      point.held_out_rtd_loss = rtd_loss / batches;
      point.held_out_rtd_accuracy = rtd_correct / std::max(1.0, tokens);
      point.held_out_replaced = replaced / std::max(1.0, tokens);
    }
    nets.train();
  };

  detail::SplitMix64 order_rng{options.seed};
  std::vector<std::size_t> order(rows.size());
  std::iota(order.begin(), order.end(), 0);
  order_rng.shuffle(order);
  std::size_t cursor = 0;
  const std::size_t B = std::min<std::size_t>(static_cast<std::size_t>(options.batch_size), rows.size());
  const std::int64_t log_every = options.eval_every > 0 ? std::max<std::int64_t>(1, std::min<std::int64_t>(100, options.eval_every))
                                                        : 100;
  double mlm_sum = 0, rtd_sum = 0;
  std::int64_t since = 0;
  // A curve point at step `at` from the training losses since the previous one, held-out figures when asked.
  const auto close_point = [&](std::int64_t at, bool evaluate) {
    PretrainPoint point;
    point.step = at;
    point.train_mlm_loss = since > 0 ? mlm_sum / static_cast<double>(since) : 0;
    point.train_rtd_loss = since > 0 ? rtd_sum / static_cast<double>(since) : 0;
    if (evaluate) evaluate_held_out(point);
    point.seconds = std::chrono::duration<double>(Clock::now() - start).count();
    result.curve.push_back(point);
    mlm_sum = rtd_sum = 0;
    since = 0;
    return point;
  };
  nets.train();
  std::int64_t step = 0;
  const std::int64_t last_step = std::min(options.steps, options.stop_after.value_or(options.steps));
  for (; step < last_step; ++step) {
    if (options.max_seconds && std::chrono::duration<double>(Clock::now() - start).count() > *options.max_seconds) break;
    if (cursor + B > order.size()) {
      order_rng.shuffle(order);
      cursor = 0;
    }
    auto [ids, mask] = detail::pad_rows(rows, order.data() + cursor, B, tok.pad_id(), at::kCPU);
    cursor += B;
    for (auto& group : optimizer.param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr_at(step));
    optimizer.zero_grad();
    const auto l = compute_losses(nets, ids, mask, tok, options.mask_probability, gen, false);
    auto loss = rtd ? l.mlm + options.rtd_weight * l.rtd : l.mlm;
    loss.backward();
    if (options.max_grad_norm > 0) torch::nn::utils::clip_grad_norm_(params, options.max_grad_norm);
    optimizer.step();
    mlm_sum += l.mlm.item<double>();
    if (rtd) rtd_sum += l.rtd.item<double>();
    ++since;

    const bool last = step + 1 == last_step;
    if ((step + 1) % log_every == 0 || last) {
      const bool evaluate = last || (options.eval_every > 0 && (step + 1) % options.eval_every == 0);
      const auto point = close_point(step + 1, evaluate);
      if (on_progress) {
        PretrainProgress p;
        p.step = step + 1;
        p.steps = last_step;
        p.mlm_loss = point.train_mlm_loss;
        p.rtd_loss = point.train_rtd_loss;
        p.eta_seconds = point.seconds * static_cast<double>(last_step - step - 1) / static_cast<double>(step + 1);
        on_progress(p);
      }
    }
  }
  result.steps_done = step;
  if (result.curve.empty() || result.curve.back().step != step) close_point(step, true);  // stopped by the time limit
  nets.eval();

  // The snapshot. Its record goes first and comes back last: a run stopped while writing is never
  // taken for a finished one (an earlier run's record survives a run that fails before this).
  fs::remove(out / "pretrain.json");
  {
    torch::NoGradGuard no_grad;
    if (rtd)
      nets.encoder->embeddings->word_embeddings->weight.copy_(nets.generator->embeddings->word_embeddings->weight +
                                                              nets.embedding_delta);
  }
  io::TensorMap encoder_tensors;
  for (const auto& item : nets.encoder->named_parameters()) {
    auto value = item.value().detach().contiguous();
    encoder_tensors["deberta." + item.key()] = options.float16 ? value.to(at::kHalf) : value;
    result.parameters += item.value().numel();
  }
  io::save_tensors((out / "model.safetensors").string(), encoder_tensors, {{"format", "pt"}});
  if (rtd) {
    io::TensorMap generator_tensors;
    for (const auto& item : nets.generator->named_parameters())
      generator_tensors["deberta." + item.key()] = item.value().detach().contiguous();
    for (const auto& item : nets.lm_head->named_parameters())
      generator_tensors["lm_predictions.lm_head." + item.key()] = item.value().detach().contiguous();
    io::save_tensors((out / "generator.safetensors").string(), generator_tensors, {{"format", "pt"}});
    io::write_file_atomic((out / "generator_config.json").string(), generator_config.to_json() + "\n");
  }
  io::write_file_atomic((out / "config.json").string(), encoder_config.to_json() + "\n");
  io::write_file_atomic((out / "spm.model").string(), io::read_text_file(spm_path));
  result.vocab_size = tok.vocab_size();
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  result.out_dir = options.out_dir;

  json curve = json::array();
  for (const auto& p : result.curve) curve.push_back(point_json(p));
  json record = {
      {"objective", options.objective},
      {"preset", options.preset},
      {"options",
       {{"steps", options.steps}, {"batch_size", options.batch_size}, {"max_length", options.max_length},
        {"learning_rate", options.learning_rate}, {"weight_decay", options.weight_decay},
        {"warmup_fraction", options.warmup_fraction}, {"max_grad_norm", options.max_grad_norm},
        {"mask_probability", options.mask_probability}, {"generator_layers", rtd ? generator_config.num_hidden_layers : 0},
        {"rtd_weight", options.rtd_weight}, {"seed", options.seed}, {"tokenizer_vocab", options.tokenizer_vocab},
        {"held_out_every", options.held_out_every}, {"float16", options.float16},
        {"tokenizer", options.tokenizer.empty() ? "trained" : "given"}}},
      {"corpus", corpus_json},
      {"synthetic_dir", options.synthetic_dir},
      {"synthetic_texts", result.synthetic_texts},
      {"train_texts", result.train_texts},
      {"held_out_texts", result.held_out_texts},
      {"vocab_size", result.vocab_size},
      {"parameters", result.parameters},
      {"steps_done", result.steps_done},
      {"seconds", result.seconds},
      {"curve", curve}};
  io::write_file_atomic((out / "pretrain.json").string(), record.dump(2) + "\n");
  return result;
}

}  // namespace grpo::train
