#include "online/trainable_state.hpp"

#include "detail/shape_string.hpp"
#include "train/adamw_state.hpp"
#include "grpo/io/tensor_io.hpp"

#include <ATen/ATen.h>

#include <stdexcept>

namespace grpo::online::detail {

using train::detail::adamw_state;
using train::detail::adamw_state_key;

void save_optimizer(const std::string& path, torch::optim::AdamW& optimizer, const NamedParams& params) {
  io::TensorMap out;
  for (const auto& [key, p] : params) {
    const auto* s = adamw_state(optimizer, p);
    out[key + ".exp_avg"] = s != nullptr ? s->exp_avg() : at::zeros_like(p);
    out[key + ".exp_avg_sq"] = s != nullptr ? s->exp_avg_sq() : at::zeros_like(p);
  }
  io::save_tensors(path, out);
}

std::map<std::string, torch::Tensor> read_optimizer(const std::string& path, const NamedParams& params) {
  auto file = io::load_tensors(path, at::kFloat);
  std::map<std::string, torch::Tensor> out;
  for (const auto& [key, p] : params)
    for (const char* suffix : {".exp_avg", ".exp_avg_sq"}) {
      const auto name = key + suffix;
      auto it = file.find(name);
      if (it == file.end()) throw std::runtime_error(path + ": missing optimizer tensor '" + name + "'");
      if (it->second.sizes() != p.sizes())
        throw std::runtime_error(path + ": optimizer tensor '" + name + "' has shape " +
                                 grpo::detail::shape_string(it->second.sizes()) + ", the adapter has " +
                                 grpo::detail::shape_string(p.sizes()));
      if (!at::isfinite(it->second).all().item<bool>())
        throw std::runtime_error(path + ": optimizer tensor '" + name + "' is not finite");
      out[name] = it->second;
    }
  for (const auto& [name, t] : file)
    if (!out.count(name)) throw std::runtime_error(path + ": tensor '" + name + "' belongs to no adapter parameter");
  return out;
}

void apply_optimizer(torch::optim::AdamW& optimizer, const NamedParams& params,
                     const std::map<std::string, torch::Tensor>& moments, std::int64_t step) {
  for (const auto& [key, p] : params) {
    if (step <= 0) {
      optimizer.state().erase(adamw_state_key(p));
      continue;
    }
    auto s = std::make_unique<torch::optim::AdamWParamState>();
    s->step(step);
    s->exp_avg(moments.at(key + ".exp_avg").to(p.device()).clone());
    s->exp_avg_sq(moments.at(key + ".exp_avg_sq").to(p.device()).clone());
    optimizer.state()[adamw_state_key(p)] = std::move(s);
  }
}

std::string bytes_to_hex(const torch::Tensor& bytes) {
  static const char* digits = "0123456789abcdef";
  auto b = bytes.contiguous().to(at::kByte);
  const auto* p = b.data_ptr<std::uint8_t>();
  std::string out;
  out.reserve(static_cast<std::size_t>(b.numel()) * 2);
  for (std::int64_t i = 0; i < b.numel(); ++i) {
    out.push_back(digits[p[i] >> 4]);
    out.push_back(digits[p[i] & 15]);
  }
  return out;
}

torch::Tensor hex_to_bytes(const std::string& hex, const std::string& source) {
  if (hex.size() % 2 != 0) throw std::runtime_error(source + ": RNG state has an odd number of hex digits");
  auto out = at::empty({static_cast<std::int64_t>(hex.size() / 2)}, at::kByte);
  auto* p = out.data_ptr<std::uint8_t>();
  auto nibble = [&](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    throw std::runtime_error(source + ": RNG state is not lower-case hex");
  };
  for (std::size_t i = 0; i < hex.size() / 2; ++i)
    p[i] = static_cast<std::uint8_t>(nibble(hex[2 * i]) * 16 + nibble(hex[2 * i + 1]));
  return out;
}

}  // namespace grpo::online::detail
