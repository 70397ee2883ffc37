#pragma once
// The subcommands of the tandem tool; each registers itself on the app and runs when chosen.

#include <CLI/CLI.hpp>

namespace tandem::cli {

/// `tandem basins`: MeanShift basins from a CSV of waiting positions.
void add_basins_command(CLI::App& app);
/// `tandem jerk`: per-sample jerk of a trajectory CSV.
void add_jerk_command(CLI::App& app);
/// `tandem drift`: path length of a trajectory CSV.
void add_drift_command(CLI::App& app);
/// `tandem demo`: the core demo (basins from generated waiting data, steered vs unsteered).
void add_demo_command(CLI::App& app);
/// `tandem record`: teleoperated demonstrations from the simulator to HDF5.
void add_record_command(CLI::App& app);
/// `tandem dataset info`: what a dataset holds, and its action leakage.
void add_dataset_command(CLI::App& app);
/// `tandem render`: a recorded episode as PNG frames and a contact sheet.
void add_render_command(CLI::App& app);

/// `tandem train`: a DiT or flow policy from a dataset.
void add_train_command(CLI::App& app);
/// `tandem sample`: one action chunk for a dataset window, as CSV.
void add_sample_command(CLI::App& app);
/// `tandem evaluate`: open-loop action error on validation demos vs the mean action.
void add_evaluate_command(CLI::App& app);
/// `tandem rollout`: closed-loop episodes of a policy in the simulator.
void add_rollout_command(CLI::App& app);
/// `tandem run`: the Controller on a robot in real time (today: the simulator, --robot sim).
void add_run_command(CLI::App& app);
/// `tandem study`: closed-loop studies (false-commitments) and `study merge` for shards.
void add_study_command(CLI::App& app);
/// `tandem serve`: a policy behind the openpi websocket protocol.
void add_serve_command(CLI::App& app);
/// `tandem proxy`: best-of-N basin steering in front of another openpi-protocol server.
void add_proxy_command(CLI::App& app);

}  // namespace tandem::cli
