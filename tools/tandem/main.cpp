// tandem: one binary, one file per subcommand.

#include <iostream>

#include "commands.hpp"
#include "tandem/core/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{"tandem: steered action-chunking policies for human-robot collaboration"};
  app.set_version_flag("--version", std::string("tandem ") + TANDEM_VERSION);
  app.require_subcommand(1);
  tandem::cli::add_basins_command(app);
  tandem::cli::add_jerk_command(app);
  tandem::cli::add_drift_command(app);
  tandem::cli::add_demo_command(app);
#ifdef TANDEM_WITH_HDF5
  tandem::cli::add_dataset_command(app);
#endif
#if defined(TANDEM_WITH_SIM) && defined(TANDEM_WITH_HDF5)
  tandem::cli::add_record_command(app);
  tandem::cli::add_render_command(app);
#endif
#ifdef TANDEM_WITH_TORCH
  tandem::cli::add_train_command(app);
  tandem::cli::add_sample_command(app);
  tandem::cli::add_evaluate_command(app);
#endif
#if defined(TANDEM_WITH_TORCH) && defined(TANDEM_WITH_SIM)
  tandem::cli::add_rollout_command(app);
  tandem::cli::add_run_command(app);
  tandem::cli::add_study_command(app);
#endif
#ifdef TANDEM_WITH_SERVER
  tandem::cli::add_serve_command(app);
  tandem::cli::add_proxy_command(app);
#endif
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const tandem::Error& e) {
    std::cerr << "tandem: error: " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    // a library beneath (torch, HDF5, JSON, the file system) failed where tandem did not check
    // first: still an error message and exit status 1, not an abort
    std::cerr << "tandem: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
