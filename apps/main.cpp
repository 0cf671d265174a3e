// grpo: the command line of the grpo-emotion library.

#include "commands.hpp"
#include "process_memory.hpp"

#include <iostream>

int main(int argc, char** argv) {
  grpo::apps::set_up_process_memory();
  CLI::App app{"grpo: a DeBERTa-v3 emotion manager that learns online with GRPO"};
  app.require_subcommand(1);
  grpo::apps::add_encode_command(app);
  grpo::apps::add_info_command(app);
  grpo::apps::add_synth_command(app);
  grpo::apps::add_pretrain_command(app);
  grpo::apps::add_sft_command(app);
  grpo::apps::add_train_command(app);
  grpo::apps::add_eval_command(app);
  grpo::apps::add_default_model_command(app);
  grpo::apps::add_online_command(app);
  grpo::apps::add_export_command(app);
  grpo::apps::add_tutor_command(app);
  grpo::apps::add_simulate_command(app);
  grpo::apps::add_report_command(app);
  grpo::apps::add_study_command(app);
  grpo::apps::add_bench_command(app);
  grpo::apps::add_serve_command(app);
  grpo::apps::add_route_command(app);
  grpo::apps::add_load_command(app);
  grpo::apps::add_keygen_command(app);
  grpo::apps::add_launch_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // One line, like every other error; the usage is one --help away.
    std::cerr << "grpo: error: " << e.what() << " (see grpo --help)\n";
    return e.get_exit_code();
  } catch (const std::exception& e) {
    std::cerr << "grpo: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
