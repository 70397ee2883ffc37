#include <fmt/format.h>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/policy.hpp"
#include "tandem/policy/threads.hpp"

namespace tandem::cli {

void add_evaluate_command(CLI::App& app) {
  struct Options {
    std::string policy;
    std::string dataset;
    int max_windows = 2000;
    std::uint64_t seed = 0;
    int threads = 1;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "evaluate", "Open-loop action error on the validation demos, against the mean action");
  cmd->add_option("--policy", o->policy, "run directory or checkpoint")->required();
  cmd->add_option("--dataset", o->dataset, "dataset (.h5); its /mask/valid demos are used")
      ->required();
  cmd->add_option("--max-windows", o->max_windows,
                  "evaluate at most this many windows (evenly spaced)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->seed, "sampling seed")->capture_default_str();
  cmd->add_option("--threads", o->threads, "torch intra-op threads")->capture_default_str();
  cmd->callback([o] {
    set_compute_threads(o->threads);
    const Policy policy = Policy::load(o->policy);
    const Dataset dataset(o->dataset);
    const std::vector<std::string> valid = dataset.mask("valid");
    if (valid.empty()) throw DataError(fmt::format("{}: /mask/valid lists no demos", o->dataset));
    // camera frames are read as windows are evaluated (a 256 MiB cache), not all loaded first
    const WindowSet windows =
        make_windows(dataset, valid, policy.config().window, o->dataset, std::size_t{256} << 20);
    const int t_pred = policy.config().window.t_pred;
    // the mean-action baseline: the training mean of each action (per chunk step when the
    // statistics are per step)
    const ActionChunk mean_chunk = policy.codec().mean_chunk();
    const int count = std::min(windows.size(), o->max_windows);
    Rng rng(o->seed);
    double policy_error = 0.0;
    double baseline_error = 0.0;
    Progress progress("evaluate", count);
    for (int i = 0; i < count; ++i) {
      const int index = static_cast<int>(static_cast<long long>(i) * windows.size() / count);
      const PolicyObservation obs =
          window_observation(windows, index, policy.config().window.image_keys);
      const ActionChunk chunk = sample_base(*policy.bind(obs), rng);
      const ActionChunk truth =
          Eigen::Map<const FrameMatrix>(windows.actions.row(index).data(), t_pred, kStateDim)
              .cast<double>();
      for (int h = 0; h < t_pred; ++h) {
        const Eigen::Vector3d p = absolute_position(truth, h, policy.mask(), obs.reference);
        policy_error += (absolute_position(chunk, h, policy.mask(), obs.reference) - p).norm();
        baseline_error +=
            (absolute_position(mean_chunk, h, policy.mask(), obs.reference) - p).norm();
      }
      progress.update(i + 1);
    }
    progress.finish();
    policy_error /= count * t_pred;
    baseline_error /= count * t_pred;
    fmt::print("windows,policy_error_m,mean_action_error_m,ratio\n{},{:.5f},{:.5f},{:.2f}\n", count,
               policy_error, baseline_error, baseline_error / policy_error);
  });
}

}  // namespace tandem::cli
