// grpo synth: generate the synthetic dialogue set and write its SFT / GRPO / test splits.

#include "commands.hpp"

#include <grpo/data/labels.hpp>
#include <grpo/data/synth.hpp>

#include <iostream>
#include <memory>
#include <string>

namespace grpo::apps {
namespace {

struct SynthArgs {
  std::string out_dir;
  data::SynthOptions options;
};

void run_synth(const SynthArgs& args) {
  const auto written = data::write_synthetic_dataset(args.out_dir, args.options);
  std::cout << "wrote " << written.set.records.size() << " interactions (seed " << args.options.seed
            << ", label noise " << args.options.label_noise << ": " << written.set.relabeled()
            << " relabelled) to " << args.out_dir << "\n\n"
            << data::describe_splits(written.splits, data::LabelSet::paper_default()) << "\n"
            << "files: sft.jsonl grpo.jsonl test.jsonl manifest.json\n";
}

}  // namespace

void add_synth_command(CLI::App& app) {
  auto args = std::make_shared<SynthArgs>();
  auto* cmd = app.add_subcommand("synth", "Generate the synthetic human-robot dialogue set; write sft.jsonl (10%), "
                                          "grpo.jsonl (81%), test.jsonl (9%) and manifest.json");
  cmd->add_option("--out", args->out_dir, "Output directory (created if needed)")->required();
  cmd->add_option("--count", args->options.count, "Number of unique interactions")
      ->capture_default_str()
      ->check(CLI::Range(std::size_t{1}, std::size_t{1000000}));
  cmd->add_option("--seed", args->options.seed, "Random seed (same seed, same files)")
      ->check(non_negative_integer())
      ->capture_default_str();
  cmd->add_option("--label-noise", args->options.label_noise,
                  "Fraction of records relabelled to a random other class, in [0, 1)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 0.999999));
  cmd->add_option("--specific-cue-rate", args->options.specific_cue_rate,
                  "Chance that an emotional phrase is class-specific rather than shared (higher = easier)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--paraphrase-rate", args->options.paraphrase_rate,
                  "Share of human utterances given one or two paraphrases (word order, question forms, politeness, contractions, fillers, punctuation, lower case, a typo)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--situation-rate", args->options.situation_rate,
                  "Share of interactions from the situation grammar (a school-age child's everyday situations, a companion robot's replies)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->callback([args] { run_synth(*args); });
}

}  // namespace grpo::apps
