#include "grpo/train/presets.hpp"

#include <stdexcept>

namespace grpo::train {
namespace {

model::DebertaConfig v3_encoder(std::int64_t layers, std::int64_t hidden, std::int64_t heads, std::int64_t inter,
                                std::int64_t buckets) {
  model::DebertaConfig c;
  c.num_hidden_layers = layers;
  c.hidden_size = hidden;
  c.num_attention_heads = heads;
  c.intermediate_size = inter;
  c.max_position_embeddings = 512;
  c.position_buckets = buckets;
  c.relative_attention = true;
  c.position_biased_input = false;
  c.c2p = c.p2c = true;
  c.share_att_key = true;
  c.norm_rel_ebd_layer_norm = true;
  c.type_vocab_size = 0;
  c.hidden_dropout_prob = 0.1;
  c.attention_probs_dropout_prob = 0.1;
  return c;
}

SftOptions scratch_options(double lr, int epochs) {
  SftOptions o;
  o.learning_rate = lr;
  o.epochs = epochs;
  o.batch_size = 16;
  o.warmup_fraction = 0.05;
  return o;
}

}  // namespace

Preset preset(const std::string& name) {
  Preset p;
  p.name = name;
  p.train_splits = {"sft", "grpo"};
  if (name == "tiny") {
    p.encoder = v3_encoder(4, 64, 4, 256, 32);
    p.tokenizer_vocab = 1000;
    p.sft = scratch_options(2e-3, 3);
    p.finetune = scratch_options(2e-4, 3);  // measured on the natural dev split (docs/training.md)
    p.finetune.average_weights = true;      // the same: +1.8 points of dev mean over five seeds
  } else if (name == "small") {
    p.encoder = v3_encoder(6, 256, 4, 1024, 64);
    p.tokenizer_vocab = 4000;
    p.sft = scratch_options(5e-4, 4);
    p.finetune = scratch_options(5e-5, 3);  // not measured: the tiny preset's ratio
  } else if (name == "base") {
    p.encoder = v3_encoder(12, 768, 12, 3072, 256);
    p.tokenizer_vocab = 8000;
    p.sft = scratch_options(1e-4, 3);
    p.finetune = scratch_options(2e-5, 3);  // not measured: the paper's rate
  } else {
    throw std::invalid_argument("unknown preset '" + name + "' (tiny, small, base)");
  }
  return p;
}

std::vector<std::string> preset_names() { return {"tiny", "small", "base"}; }

SftOptions pretrained_sft_options() { return SftOptions{}; }

}  // namespace grpo::train
