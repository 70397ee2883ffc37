#include <fmt/format.h>

#include <numeric>
#include <optional>

#include "commands.hpp"
#include "policy_source.hpp"
#include "progress.hpp"
#include "safety_options.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/runtime/transition.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/sim/recorder.hpp"
#include "tandem/study/people_report.hpp"
#include "tandem/study/rollout.hpp"

namespace tandem::cli {

namespace {

struct RolloutOptions {
  PolicySource source;
  std::string task = "mini-chair";
  std::string profile = "held-out-1";
  std::string population;
  std::string training_population = "demonstrators";
  std::string report;
  int episodes = 10;
  int t_exec = 8;
  double speed = 1.0;
  SafetyOptions safety;
  double latency_ms = 0.0;
  bool blocking = false;
  bool idle = false;
  bool overwrite = false;
  bool record_images = false;
  double time_limit = 0.0;
  std::uint64_t seed = 1000;
  std::string out;
};

void print_stats_row(const std::string& label, const sim::EpisodeStats& s, int chunks) {
  fmt::print("{:>8} {:>8.2f} {:>7.1f} {:>7.1f} {:>7.1f} {:>5} {:>5} {:>5} {:>5} {:>5} {:>6} {}\n",
             label, s.progress, s.duration, s.robot_active, s.human_wait, s.mistakes, s.failures,
             s.false_starts, s.false_commitments, s.handover_collisions, chunks,
             s.success ? "yes" : "no");
}

// who each episode's person was, and completion inside and outside the training range
void print_people(const std::vector<PersonOutcome>& people, const sim::Population& training) {
  fmt::print("{:>8} {:>7} {:>6} {:>6} {:>6} {:>6} {:>7} {:>4} {:>6} {}\n", "episode", "height",
             "reach", "speed", "work", "pause", "offset", "left", "inside", "success");
  for (std::size_t i = 0; i < people.size(); ++i) {
    const sim::CollaboratorProfile& p = people[i].person;
    const bool covered = training.covers(p);
    fmt::print("{:>8} {:>7.3f} {:>6.3f} {:>6.3f} {:>6.2f} {:>6.2f} {:>7.3f} {:>4} {:>6} {}\n", i,
               p.hand_height, p.reach, p.speed, 0.5 * (p.work.low + p.work.high),
               0.5 * (p.pause.low + p.pause.high), p.handover_offset, p.left_handed ? "yes" : "no",
               covered ? "yes" : "no", people[i].stats.success ? "yes" : "no");
  }
  const RangeCompletion c = completion_by_range(people, training);
  fmt::print("inside the range of {}: {} of {} completed; outside: {} of {}\n", training.name,
             c.inside_completed, c.inside, c.outside_completed, c.outside);
}

void run_rollouts(const RolloutOptions& o) {
  double policy_rate_hz = 10.0;
  const std::unique_ptr<ChunkPolicy> policy = make_policy(o.source, policy_rate_hz);
  std::optional<sim::Population> population;
  if (!o.population.empty()) population = sim::population_by_name(o.population);
  const sim::Population training = sim::population_by_name(o.training_population);
  RolloutConfig config;
  config.env.task = o.task;
  config.env.profile = population ? population->person(0, o.seed) : sim::profile_by_name(o.profile);
  config.env.idle = o.idle;
  config.env.time_limit = o.time_limit;
  config.executor.t_pred = policy->horizon();
  config.executor.t_exec = o.t_exec;
  config.executor.speed = o.speed;
  config.executor.policy_rate_hz = policy_rate_hz;
  config.executor.latency_s = o.latency_ms / 1000.0;
  config.executor.mode =
      o.blocking || o.latency_ms == 0.0 ? InferenceMode::kBlocking : InferenceMode::kAsync;
  config.limits = o.safety.apply();
  config.record_images = o.record_images;
  transition_strategy(o.source.transition).apply(config.executor);
  Rollout rollout(config, *policy);
  std::optional<DatasetWriter> writer;
  if (!o.out.empty())
    writer.emplace(o.out, sim::dataset_info(rollout.env().options()), o.overwrite);
  fmt::print("{} on {} with {}: T_a {}, speed {}, {}{}latency {} ms, transition {}\n",
             o.source.remote.empty() ? o.source.policy : o.source.remote, o.task,
             population ? "people of " + population->name : o.profile, o.t_exec, o.speed,
             o.source.steering.steer ? "steer " : "", o.source.steering.pull ? "pull " : "",
             o.latency_ms, o.source.transition);
  fmt::print("safety: {}\n", describe(config.limits, config.executor.control_period()));
  std::vector<sim::EpisodeStats> all;
  std::vector<int> chunks;
  double policy_s = 0.0;
  double simulator_s = 0.0;
  Progress progress("rollout", o.episodes);
  std::vector<PersonOutcome> people;
  for (int i = 0; i < o.episodes; ++i) {
    const std::uint64_t seed = o.seed + static_cast<std::uint64_t>(i);
    Rng rng(seed);
    const double limit = rollout.env().time_limit();
    // a population gives every episode a new person
    sim::ResetOptions reset;
    if (population) reset.profile = population->person(i, o.seed);
    RolloutEpisode ep = rollout.run(
        seed, rng,
        [&](double t) {
          progress.update(i, fmt::format("episode {} at {:.0f}/{:.0f} s", i + 1, t, limit));
        },
        reset);
    if (writer) writer->append(ep.record);
    people.push_back({rollout.env().options().profile, seed, ep.stats});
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
  if (population) print_people(people, training);
  if (!o.report.empty()) {
    write_people_report(
        o.report,
        fmt::format("{} on {} with {}", o.source.remote.empty() ? o.source.policy : o.source.remote,
                    o.task, population ? population->name : o.profile),
        people, training);
    fmt::print("report -> {}/index.html\n", o.report);
  }
  fmt::print("wall time: policy {:.3f} s (network{}), simulator {:.1f} s\n", policy_s,
             o.source.remote.empty() ? (o.source.steering.any() ? " and steering" : "")
                                     : ", steering and network",
             simulator_s);
}

}  // namespace

void add_rollout_command(CLI::App& app) {
  auto o = std::make_shared<RolloutOptions>();
  CLI::App* cmd =
      app.add_subcommand("rollout", "Closed-loop episodes of a policy in the simulator");
  add_policy_source_options(*cmd, o->source);
  cmd->add_option("--task", o->task, "mini-chair, abstract-assembly or radio")
      ->capture_default_str();
  CLI::Option* profile =
      cmd->add_option("--profile", o->profile, "collaborator profile")->capture_default_str();
  cmd->add_option("--population", o->population,
                  "a new person per episode: new-inside, new-outside, demonstrators or a "
                  "population file (.yaml)")
      ->excludes(profile);
  cmd->add_option("--training-population", o->training_population,
                  "the population the policy was trained on: who counts as inside its range")
      ->capture_default_str();
  cmd->add_option("--report", o->report,
                  "folder for people.csv, people.svg and a report page (outcome by person)");
  cmd->add_option("--episodes", o->episodes, "episodes")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--t-exec", o->t_exec, "T_a: actions executed per chunk")->capture_default_str();
  cmd->add_option("--speed", o->speed, "execution rate / training rate")->capture_default_str();
  add_safety_options(*cmd, o->safety);
  cmd->add_option("--latency-ms", o->latency_ms, "simulated inference latency")
      ->capture_default_str();
  cmd->add_flag("--blocking", o->blocking,
                "the robot waits for each chunk (default with latency: async)");
  cmd->add_flag("--idle", o->idle, "idle trials (robot holding the tool, person idle)");
  cmd->add_option("--time-limit", o->time_limit, "seconds per episode (0: the task's)");
  cmd->add_option("--seed", o->seed, "first episode seed")->capture_default_str();
  cmd->add_option("--out", o->out, "rollout log (.h5)");
  cmd->add_flag("--overwrite", o->overwrite, "replace an existing --out file");
  cmd->add_flag("--record-images", o->record_images,
                "keep the policy's camera images in --out (0.85 MB per simulated second for two "
                "84 px cameras at speed 1)");
  cmd->callback([o] { run_rollouts(*o); });
}

}  // namespace tandem::cli
