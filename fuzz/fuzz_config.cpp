// config.json, labels.json and CURVE certificates: refused in one line, or a configuration / label
// set / key pair that holds up.
#include "fuzz_util.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/io/curve_certificate.hpp>
#include <grpo/model/config.hpp>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto s = grpo::fuzz::text(data, size);
  grpo::fuzz::refuse_cleanly([&] {
    const auto c = grpo::model::parse_deberta_config(s, "config.json");
    grpo::fuzz::require(c.hidden_size > 0 && c.num_hidden_layers > 0 && c.num_attention_heads > 0, "positive sizes");
    grpo::fuzz::require(c.hidden_size % c.num_attention_heads == 0, "heads divide the hidden size");
  });
  grpo::fuzz::refuse_cleanly([&] {
    const auto labels = grpo::data::LabelSet::parse(s, "labels.json");
    for (std::size_t k = 0; k < labels.size(); ++k) {
      grpo::fuzz::require(labels.index_of(labels.display(k)) == k, "a display name finds its class");
      grpo::fuzz::require(labels.index_of(labels.name(k)) == k, "a name finds its class");
    }
  });
  grpo::fuzz::refuse_cleanly([&] {
    const auto c = grpo::io::parse_curve_certificate(s, "peer.key");
    grpo::fuzz::require(grpo::io::is_z85_key(c.public_key), "the public key is Z85");
    grpo::fuzz::require(c.secret_key.empty() || grpo::io::is_z85_key(c.secret_key), "the secret key is Z85");
    const auto back = grpo::io::parse_curve_certificate(grpo::io::curve_certificate_text(c, !c.secret_key.empty()), "again");
    grpo::fuzz::require(back.public_key == c.public_key && back.secret_key == c.secret_key, "a certificate round trips");
  });
  return 0;
}
