#include <fmt/format.h>

#include <numeric>

#include "commands.hpp"
#include "progress.hpp"
#include "steering_options.hpp"
#include "tandem/core/error.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/sim/recorder.hpp"
#ifdef TANDEM_WITH_SERVER
#include "tandem/serve/remote_policy.hpp"
#endif
#include "tandem/study/local_policy.hpp"

namespace tandem::cli {

namespace {

struct RolloutOptions {
  std::string policy;
  std::string task = "mini-chair";
  std::string profile = "held-out-1";
  int episodes = 10;
  std::string remote;
  int t_exec = 8;
  double speed = 1.0;
  SteeringOptions steering;
  double latency_ms = 0.0;
  bool blocking = false;
  bool idle = false;
  bool overwrite = false;
  double time_limit = 0.0;
  std::uint64_t seed = 1000;
  std::string out;
  int threads = 1;
};

void print_stats_row(const std::string& label, const sim::EpisodeStats& s, int chunks) {
  fmt::print("{:>8} {:>8.2f} {:>7.1f} {:>7.1f} {:>7.1f} {:>5} {:>5} {:>5} {:>5} {:>5} {:>6} {}\n",
             label, s.progress, s.duration, s.robot_active, s.human_wait, s.mistakes, s.failures,
             s.false_starts, s.false_commitments, s.handover_collisions, chunks,
             s.success ? "yes" : "no");
}

// the policy the options name: a checkpoint run in-process, or a remote openpi server
std::unique_ptr<ChunkPolicy> make_policy(const RolloutOptions& o, double& policy_rate_hz) {
  if (o.policy.empty() == o.remote.empty())
    throw ConfigError("give either --policy runs/NAME or --remote ws://host:port");
  if (!o.remote.empty()) {
#ifndef TANDEM_WITH_SERVER
    throw ConfigError("--remote: this tandem was built without the server (TANDEM_WITH_SERVER)");
#else
    if (o.steering.any()) {
      throw ConfigError(
          "with --remote the server samples and steers: start `tandem serve` with --steer/--pull");
    }
    auto remote = std::make_unique<serve::RemotePolicy>(o.remote);
    policy_rate_hz = remote->policy_rate_hz();
    return remote;
#endif
  }
  set_compute_threads(o.threads);
  Policy policy = Policy::load(o.policy);
  policy_rate_hz = policy.config().window.policy_rate_hz;
  return std::make_unique<LocalPolicy>(std::move(policy), make_steering(o.steering));
}

void run_rollouts(const RolloutOptions& o) {
  double policy_rate_hz = 10.0;
  const std::unique_ptr<ChunkPolicy> policy = make_policy(o, policy_rate_hz);
  RolloutConfig config;
  config.env.task = o.task;
  config.env.profile = sim::profile_by_name(o.profile);
  config.env.idle = o.idle;
  config.env.time_limit = o.time_limit;
  config.executor.t_pred = policy->horizon();
  config.executor.t_exec = o.t_exec;
  config.executor.speed = o.speed;
  config.executor.policy_rate_hz = policy_rate_hz;
  config.executor.latency_s = o.latency_ms / 1000.0;
  config.executor.mode =
      o.blocking || o.latency_ms == 0.0 ? InferenceMode::kBlocking : InferenceMode::kAsync;
  Rollout rollout(config, *policy);
  std::optional<DatasetWriter> writer;
  if (!o.out.empty()) {
    DatasetInfo info;
    info.task = o.task;
    info.fps = rollout.env().options().control_hz;
    info.env_config_json = sim::env_config_json(rollout.env().options());
    info.phase_codes = sim::collaborator_phase_codes();
    writer.emplace(o.out, info, o.overwrite);
  }
  fmt::print("{} on {} with {}: T_a {}, speed {}, {}{}latency {} ms\n",
             o.remote.empty() ? o.policy : o.remote, o.task, o.profile, o.t_exec, o.speed,
             o.steering.steer ? "steer " : "", o.steering.pull ? "pull " : "", o.latency_ms);
  std::vector<sim::EpisodeStats> all;
  std::vector<int> chunks;
  double policy_s = 0.0;
  double simulator_s = 0.0;
  Progress progress("rollout", o.episodes);
  std::vector<std::string> lines;
  for (int i = 0; i < o.episodes; ++i) {
    Rng rng(o.seed + static_cast<std::uint64_t>(i));
    const double limit = rollout.env().time_limit();
    RolloutEpisode ep = rollout.run(o.seed + static_cast<std::uint64_t>(i), rng, [&](double t) {
      progress.update(i, fmt::format("episode {} at {:.0f}/{:.0f} s", i + 1, t, limit));
    });
    if (writer) writer->append(ep.record);
    all.push_back(ep.stats);
    chunks.push_back(ep.chunks);
    policy_s += ep.policy_wall_s;
    simulator_s += ep.simulator_wall_s;
  }
  progress.update(o.episodes);
  progress.finish();
  if (writer) writer->close(0);
  fmt::print("{:>8} {:>8} {:>7} {:>7} {:>7} {:>5} {:>5} {:>5} {:>5} {:>5} {:>6} {}\n", "episode",
             "progress", "time_s", "robot_s", "wait_s", "mist", "fail", "fs", "fc", "coll",
             "chunks", "success");
  sim::EpisodeStats total;
  int successes = 0;
  for (std::size_t i = 0; i < all.size(); ++i) {
    print_stats_row(std::to_string(i), all[i], chunks[i]);
    total.progress += all[i].progress / all.size();
    total.duration += all[i].duration / all.size();
    total.robot_active += all[i].robot_active / all.size();
    total.human_wait += all[i].human_wait / all.size();
    total.mistakes += all[i].mistakes;
    total.failures += all[i].failures;
    total.false_starts += all[i].false_starts;
    total.false_commitments += all[i].false_commitments;
    total.handover_collisions += all[i].handover_collisions;
    successes += all[i].success ? 1 : 0;
  }
  total.success = successes == static_cast<int>(all.size());
  print_stats_row("all", total, std::accumulate(chunks.begin(), chunks.end(), 0));
  fmt::print("{} of {} episodes completed{}\n", successes, all.size(),
             o.out.empty() ? "" : " -> " + o.out);
  fmt::print(
      "wall time: policy {:.1f} s (network{}), simulator {:.1f} s\n", policy_s,
      o.remote.empty() ? (o.steering.any() ? " and steering" : "") : ", steering and network",
      simulator_s);
}

}  // namespace

void add_rollout_command(CLI::App& app) {
  auto o = std::make_shared<RolloutOptions>();
  CLI::App* cmd =
      app.add_subcommand("rollout", "Closed-loop episodes of a policy in the simulator");
  cmd->add_option("--policy", o->policy, "run directory or checkpoint");
  cmd->add_option("--remote", o->remote,
                  "an openpi-protocol server (tandem serve) instead: ws://host:port");
  cmd->add_option("--task", o->task, "mini-chair, abstract-assembly or radio")
      ->capture_default_str();
  cmd->add_option("--profile", o->profile, "collaborator profile")->capture_default_str();
  cmd->add_option("--episodes", o->episodes, "episodes")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--t-exec", o->t_exec, "T_a: actions executed per chunk")->capture_default_str();
  cmd->add_option("--speed", o->speed, "execution rate / training rate")->capture_default_str();
  add_steering_options(*cmd, o->steering);
  cmd->add_option("--latency-ms", o->latency_ms, "simulated inference latency")
      ->capture_default_str();
  cmd->add_flag("--blocking", o->blocking,
                "the robot waits for each chunk (default with latency: async)");
  cmd->add_flag("--idle", o->idle, "idle trials (robot holding the tool, person idle)");
  cmd->add_option("--time-limit", o->time_limit, "seconds per episode (0: the task's)");
  cmd->add_option("--seed", o->seed, "first episode seed")->capture_default_str();
  cmd->add_option("--out", o->out, "rollout log (.h5)");
  cmd->add_flag("--overwrite", o->overwrite, "replace an existing --out file");
  cmd->add_option("--threads", o->threads, "torch intra-op threads")->capture_default_str();
  cmd->callback([o] { run_rollouts(*o); });
}

}  // namespace tandem::cli
