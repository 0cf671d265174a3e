#include "online/state_restore.hpp"

#include "io/file_util.hpp"
#include "online/trainable_state.hpp"

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>

#include <filesystem>
#include <stdexcept>

namespace grpo::online::detail {

namespace fs = std::filesystem;
using nlohmann::json;

json state_options(const OnlineOptions& o, const policy::AdapterOptions& a, std::int64_t num_layers) {
  json out = {{"group_size", o.group_size},
              {"lora_rank", a.lora.r()},
              {"lora_alpha", a.lora.alpha()},
              {"layers", a.resolved_layers(num_layers)},
              {"targets", a.targets},
              {"head", a.head == policy::HeadMode::kFullCopy ? "copy" : a.head == policy::HeadMode::kLora ? "lora" : "frozen"}};
  if (!a.target_pattern.empty()) out["target_pattern"] = a.target_pattern;  // absent in states made before it
  return out;
}

std::optional<RestoredState> restore_state(CheckpointStore& store, const OnlineOptions& options,
                                           policy::EmotionPolicyImpl& serving, const std::string& fingerprint,
                                           std::vector<std::string>& notes) {
  const auto num_layers = serving.config().num_hidden_layers;
  // A state made for another policy is refused outright (not a reason to fall back).
  for (const auto& c : store.candidates()) {
    const auto path = (fs::path(c.path) / "learner.json").string();
    std::string text;
    try {
      text = io::read_text_file(path);
    } catch (const std::exception&) {
      continue;
    }
    LearnerState s;
    try {
      s = LearnerState::parse(text, path);
    } catch (const std::exception&) {
      continue;
    }
    if (s.fingerprint != fingerprint)
      throw std::runtime_error("state " + options.state_dir + " was made for another policy (fingerprint " +
                               s.fingerprint + ", " + options.policy_dir + " has " + fingerprint +
                               "); use a new --state directory");
    break;
  }
  // Checkpoints count once CURRENT names one; without CURRENT, what is there was cut short
  // before its first commit.
  const bool committed = fs::exists(fs::path(options.state_dir) / "CURRENT");
  if (!committed)
    for (const auto& c : store.candidates()) notes.push_back("ignored uncommitted " + c.path);
  auto attempt = !committed ? LoadAttempt<RestoredState>{} : load_newest<RestoredState>(store, [&](const CheckpointStore::Entry& e) {
    RestoredState ls;
    ls.dir = e.path;
    const auto path = (fs::path(e.path) / "learner.json").string();
    ls.learner = LearnerState::parse(io::read_text_file(path), path);
    ls.adapters = policy::load_adapters(serving, (fs::path(e.path) / "adapters").string(), fingerprint);
    try {
      ls.moments = read_optimizer((fs::path(e.path) / "optimizer.safetensors").string(), policy::adapter_state(serving));
      auto probe = at::make_generator<at::CPUGeneratorImpl>(0);
      try {
        probe.set_state(hex_to_bytes(ls.learner.rng_hex, path));
      } catch (const c10::Error& e) {
        throw std::runtime_error(path + ": the RNG state does not fit this libtorch's generator");
      }
    } catch (...) {
      policy::remove_adapters(serving);
      throw;
    }
    return ls;
  });
  for (const auto& f : attempt.failures) notes.push_back("damaged checkpoint skipped: " + f);
  if (!attempt.value && committed)
    throw std::runtime_error("state " + options.state_dir + ": no checkpoint could be loaded (" +
                             (attempt.failures.empty() ? std::string("none found") : attempt.failures.back()) + ")");
  auto state = std::move(attempt.value);
  // A damaged checkpoint newer than the one loaded is moved aside (kept for inspection), so that
  // the next commit keeps the loaded one as its predecessor instead of the damaged one.
  if (state && !options.no_update)
    for (const auto& c : store.candidates())
      if (c.number > attempt.entry.number) {
        const auto aside = fs::path(options.state_dir) / ("damaged-" + CheckpointStore::dir_name(c.number));
        std::error_code ec;
        fs::remove_all(aside, ec);
        fs::rename(c.path, aside, ec);
        if (!ec) notes.push_back("moved the damaged " + c.path + " to " + aside.string());
      }
  if (!state) return state;
  const auto expected = state->learner.options;
  const auto actual = state_options(options, state->adapters, num_layers);
  if (expected.contains("group_size") && expected.at("group_size") != actual.at("group_size"))
    throw std::runtime_error("state " + options.state_dir + " was trained with group size " +
                             expected.at("group_size").dump() + ", not " + actual.at("group_size").dump());
  if (!options.init_adapters.empty()) {
    const auto init = policy::read_adapter_config(options.init_adapters);
    const auto init_opts = state_options(options, init, num_layers);
    if (init.fingerprint != "" && init.fingerprint != fingerprint)
      throw std::runtime_error(options.init_adapters + ": adapters made for another policy (fingerprint " +
                               init.fingerprint + ", the policy has " + fingerprint + ")");
    for (const char* k : {"lora_rank", "lora_alpha", "layers", "targets", "head", "target_pattern"})
      if (init_opts.value(k, json()) != actual.value(k, json()))
        throw std::runtime_error("--init-adapters " + options.init_adapters + " differs from the state's adapters (" +
                                 k + " " + init_opts.value(k, json()).dump() + " vs " + actual.value(k, json()).dump() + ")");
    notes.push_back("the state's adapters are used; " + options.init_adapters + " was only checked against them");
  }
  return state;
}

}  // namespace grpo::online::detail
