#include "grpo/model/config.hpp"

#include "io/file_util.hpp"

#include <algorithm>
#include <cctype>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace grpo::model {
namespace {

using nlohmann::json;

std::string lower_trim(std::string s) {
  auto not_space = [](unsigned char c) { return !std::isspace(c); };
  s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
  s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// "p2c|c2p" or ["p2c", "c2p"] -> {"p2c", "c2p"}, as transformers normalises them.
std::vector<std::string> string_or_list(const json& value, const std::string& key, const std::string& source) {
  std::vector<std::string> out;
  if (value.is_null()) return out;
  if (value.is_string()) {
    std::stringstream ss(value.get<std::string>());
    std::string item;
    while (std::getline(ss, item, '|'))
      if (auto v = lower_trim(item); !v.empty()) out.push_back(v);
    return out;
  }
  if (value.is_array()) {
    for (const auto& item : value) {
      if (!item.is_string()) throw std::runtime_error(source + ": '" + key + "' must hold strings, got " + item.dump());
      out.push_back(lower_trim(item.get<std::string>()));
    }
    return out;
  }
  throw std::runtime_error(source + ": '" + key + "' must be a string or a list of strings, got " + value.dump());
}

template <typename T>
void read(const json& j, const char* key, T& field, const std::string& source) {
  auto it = j.find(key);
  if (it == j.end() || it->is_null()) return;
  try {
    if constexpr (std::is_same_v<T, bool>) {
      if (!it->is_boolean()) throw std::runtime_error("expected true or false");
      field = it->get<bool>();
    } else if constexpr (std::is_integral_v<T>) {
      if (!it->is_number_integer()) throw std::runtime_error("expected an integer");
      field = it->get<T>();
    } else if constexpr (std::is_floating_point_v<T>) {
      if (!it->is_number()) throw std::runtime_error("expected a number");
      field = it->get<T>();
    } else {
      if (!it->is_string()) throw std::runtime_error("expected a string");
      field = it->get<T>();
    }
  } catch (const std::exception& e) {
    throw std::runtime_error(source + ": key '" + key + "': " + e.what() + ", got " + it->dump());
  }
}

}  // namespace

DebertaConfig parse_deberta_config(const std::string& json_text, const std::string& source) {
  json j = json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) throw std::runtime_error(source + ": not valid JSON");
  if (!j.is_object()) throw std::runtime_error(source + ": expected a JSON object");

  DebertaConfig c;
  read(j, "model_type", c.model_type, source);
  if (c.model_type == kPolicyModelType) c.model_type = "deberta-v2";  // a policy's encoder
  read(j, "vocab_size", c.vocab_size, source);
  read(j, "hidden_size", c.hidden_size, source);
  read(j, "num_hidden_layers", c.num_hidden_layers, source);
  read(j, "num_attention_heads", c.num_attention_heads, source);
  read(j, "intermediate_size", c.intermediate_size, source);
  read(j, "hidden_act", c.hidden_act, source);
  read(j, "hidden_dropout_prob", c.hidden_dropout_prob, source);
  read(j, "attention_probs_dropout_prob", c.attention_probs_dropout_prob, source);
  read(j, "max_position_embeddings", c.max_position_embeddings, source);
  read(j, "type_vocab_size", c.type_vocab_size, source);
  read(j, "initializer_range", c.initializer_range, source);
  read(j, "layer_norm_eps", c.layer_norm_eps, source);
  read(j, "relative_attention", c.relative_attention, source);
  read(j, "max_relative_positions", c.max_relative_positions, source);
  read(j, "pad_token_id", c.pad_token_id, source);
  read(j, "position_biased_input", c.position_biased_input, source);
  read(j, "position_buckets", c.position_buckets, source);
  read(j, "share_att_key", c.share_att_key, source);
  read(j, "embedding_size", c.embedding_size, source);
  read(j, "attention_head_size", c.attention_head_size, source);
  read(j, "conv_kernel_size", c.conv_kernel_size, source);

  if (auto it = j.find("pos_att_type"); it != j.end()) {
    for (const auto& t : string_or_list(*it, "pos_att_type", source)) {
      if (t == "c2p") c.c2p = true;
      else if (t == "p2c") c.p2c = true;
      else throw std::invalid_argument(source + ": pos_att_type '" + t + "' is not supported (only c2p and p2c)");
    }
  }
  if (auto it = j.find("norm_rel_ebd"); it != j.end()) {
    for (const auto& t : string_or_list(*it, "norm_rel_ebd", source)) {
      if (t == "layer_norm") c.norm_rel_ebd_layer_norm = true;
      else if (t != "none") throw std::invalid_argument(source + ": norm_rel_ebd '" + t + "' is not supported");
    }
  }
  c.hidden_act = lower_trim(c.hidden_act);
  c.validate(source);
  return c;
}

DebertaConfig load_deberta_config(const std::string& path) {
  return parse_deberta_config(io::read_text_file(path), path);
}

void DebertaConfig::validate(const std::string& source) const {
  auto bad = [&](const std::string& what) { throw std::invalid_argument(source + ": " + what); };
  if (model_type != "deberta-v2")
    bad("model_type '" + model_type + "' is not supported (grpo implements DeBERTa-v2/v3, model_type \"deberta-v2\")");
  auto positive = [&](const char* key, std::int64_t v) {
    if (v <= 0) bad(std::string(key) + " must be positive, got " + std::to_string(v));
  };
  positive("vocab_size", vocab_size);
  positive("hidden_size", hidden_size);
  positive("num_hidden_layers", num_hidden_layers);
  positive("num_attention_heads", num_attention_heads);
  positive("intermediate_size", intermediate_size);
  positive("max_position_embeddings", max_position_embeddings);
  if (attention_head_size <= 0 && hidden_size % num_attention_heads != 0)
    bad("hidden_size " + std::to_string(hidden_size) + " is not a multiple of num_attention_heads " +
        std::to_string(num_attention_heads));
  if (type_vocab_size < 0) bad("type_vocab_size must be >= 0");
  if (!(layer_norm_eps > 0)) bad("layer_norm_eps must be positive");
  if (pad_token_id < 0 || pad_token_id >= vocab_size) bad("pad_token_id " + std::to_string(pad_token_id) + " is outside the vocabulary");
  if (conv_kernel_size > 0)
    bad("conv_kernel_size " + std::to_string(conv_kernel_size) +
        " is not supported: the DeBERTa-v2 ConvLayer is not implemented (DeBERTa-v3 models have none)");
  if (hidden_act != "gelu" && hidden_act != "gelu_new" && hidden_act != "gelu_pytorch_tanh" && hidden_act != "relu" &&
      hidden_act != "tanh")
    bad("hidden_act '" + hidden_act + "' is not supported (gelu, gelu_new, gelu_pytorch_tanh, relu, tanh)");
  if (relative_attention && attention_span() <= 0) bad("relative attention needs a positive attention span");
}

std::string DebertaConfig::to_json() const {
  json j;
  j["model_type"] = model_type;
  j["vocab_size"] = vocab_size;
  j["hidden_size"] = hidden_size;
  j["num_hidden_layers"] = num_hidden_layers;
  j["num_attention_heads"] = num_attention_heads;
  j["intermediate_size"] = intermediate_size;
  j["hidden_act"] = hidden_act;
  j["hidden_dropout_prob"] = hidden_dropout_prob;
  j["attention_probs_dropout_prob"] = attention_probs_dropout_prob;
  j["max_position_embeddings"] = max_position_embeddings;
  j["type_vocab_size"] = type_vocab_size;
  j["initializer_range"] = initializer_range;
  j["layer_norm_eps"] = layer_norm_eps;
  j["relative_attention"] = relative_attention;
  j["max_relative_positions"] = max_relative_positions;
  j["pad_token_id"] = pad_token_id;
  j["position_biased_input"] = position_biased_input;
  json pos = json::array();
  if (p2c) pos.push_back("p2c");
  if (c2p) pos.push_back("c2p");
  j["pos_att_type"] = pos;
  j["position_buckets"] = position_buckets;
  j["share_att_key"] = share_att_key;
  j["norm_rel_ebd"] = norm_rel_ebd_layer_norm ? "layer_norm" : "none";
  if (embedding_size > 0) j["embedding_size"] = embedding_size;
  if (attention_head_size > 0) j["attention_head_size"] = attention_head_size;
  j["conv_kernel_size"] = conv_kernel_size;
  return j.dump(2);
}

}  // namespace grpo::model
