#include <fmt/format.h>
#include <fmt/ranges.h>

#include <fstream>
#include <thread>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/study/data_budget_study.hpp"
#include "tandem/study/false_commitment_study.hpp"
#include "tandem/study/jerk_study.hpp"
#include "tandem/study/models_speed_study.hpp"
#include "tandem/study/people_study.hpp"
#include "tandem/study/steering_video.hpp"
#include "tandem/study/study_shards.hpp"
#include "tandem/study/transitions_study.hpp"
#include "tandem/study/user_study.hpp"

namespace tandem::cli {

namespace {

// a study's config with what only the command line has
template <class Config>
struct StudyCli {
  Config config;
  std::string out;
  std::string shard = "0/1";
};

void print_summary(const std::filesystem::path& dir) {
  std::ifstream in(dir / "summary.md");
  fmt::print("{}\nreport: {}\n", std::string(std::istreambuf_iterator<char>(in), {}),
             (dir / "index.html").string());
}

// the options every study has; where it writes, its threads and its shard are not part of the
// study's options that shards of one run must share (study.json)
template <class Config>
void add_common_options(CLI::App& cmd, StudyCli<Config>& s) {
  Config& c = s.config;
  c.jobs = std::max(1U, std::thread::hardware_concurrency());
  cmd.add_option("--basins", c.basins, "basins JSON (steered or pulled conditions)");
  cmd.add_option("--out", s.out, "results folder")->required()->configurable(false);
  cmd.add_option("--speed", c.speed, "the speed-up of \"speed\" conditions")->capture_default_str();
  CLI::Option* profile =
      cmd.add_option("--profile", c.profile, "collaborator profile")->capture_default_str();
  cmd.add_option("--population", c.population,
                 "trial k meets person k of a population (new-inside, new-outside, demonstrators "
                 "or a .yaml file) in every cell")
      ->excludes(profile);
  cmd.add_option("--seed", c.seed, "first seed")->capture_default_str();
  cmd.add_option("--particles", c.particles, "M for steering")->capture_default_str();
  cmd.add_option("--latency-ms", c.latency_ms,
                 "simulated inference latency (async execution, as tandem rollout)")
      ->capture_default_str();
  cmd.add_option("--jobs", c.jobs, "trials in parallel (default: all cores)")
      ->capture_default_str()
      ->configurable(false);
  cmd.add_option("--shard", s.shard, "run shard i of n (then `tandem study merge`)")
      ->capture_default_str()
      ->configurable(false);
}

// runs a study with a progress bar, writes its report and study.json, prints its summary
template <class Config, class Run, class Write>
void run_study(const CLI::App& cmd, StudyCli<Config>& s, Run run, Write write) {
  const std::string name = cmd.get_name();
  s.config.shard = Shard::parse(s.shard);
  if (s.config.shard.count > 1) fmt::print("{}: shard {}\n", name, s.config.shard.name());
  set_compute_threads(1);  // one torch thread per trial; trials run in parallel instead
  Progress progress(name, 1);
  const auto rows = run(s.config, [&](int done, int total) {
    progress.set_total(total);
    progress.update(done, fmt::format("{} of {} trials", done, total));
  });
  progress.finish();
  write(s.out, rows);
  write_study_manifest(s.out, {name, s.config.shard, cmd.config_to_str(true, false)});
  print_summary(s.out);
}

}  // namespace

void add_study_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("study", "Closed-loop studies that reproduce the paper");
  cmd->require_subcommand(1);

  auto fc = std::make_shared<StudyCli<FalseCommitmentConfig>>();
  CLI::App* fcc = cmd->add_subcommand(
      "false-commitments", "Idle trials at the pre-hand-over boundary: drift, false commitments");
  fcc->add_option("--policy", fc->config.policy,
                  "run directory or checkpoint, or ws://host:port of tandem serve / proxy")
      ->required();
  add_common_options(*fcc, *fc);
  fcc->add_option("--t-exec", fc->config.t_exec, "T_a values, e.g. 4,16")
      ->delimiter(',')
      ->capture_default_str();
  fcc->add_option("--conditions", fc->config.conditions,
                  "speed, speed+pull, speed+steer, speed+steer+pull")
      ->delimiter(',')
      ->capture_default_str();
  fcc->add_option("--trials", fc->config.trials, "idle trials per cell")->capture_default_str();
  fcc->add_option("--duration", fc->config.duration_s, "simulated seconds per trial")
      ->capture_default_str();
  fcc->callback([fc, fcc] {
    run_study(*fcc, *fc, run_false_commitment_study, write_false_commitment_report);
  });

  auto tr = std::make_shared<StudyCli<TransitionsConfig>>();
  CLI::App* trc = cmd->add_subcommand(
      "transitions",
      "Every chunk-transition strategy on the same idle trials and task episodes, per latency");
  trc->add_option("--policy", tr->config.policy, "Mini-Chair run directory or checkpoint")
      ->required();
  add_common_options(*trc, *tr);
  trc->get_option("--latency-ms")
      ->delimiter(',')
      ->description("simulated inference latencies, e.g. 0,100,300");
  trc->add_option("--weak-policy", tr->config.weak_policy,
                  "BID's weaker policy (an early checkpoint); without it BID has no forward "
                  "contrast");
  trc->add_option("--strategies", tr->config.strategies,
                  fmt::format("cells: {} with optional +steer / +pull",
                              fmt::join(transition_strategy_names(), ", ")))
      ->delimiter(',')
      ->capture_default_str();
  trc->add_option("--idle-trials", tr->config.idle_trials, "idle trials per cell")
      ->capture_default_str();
  trc->add_option("--duration", tr->config.duration_s, "simulated seconds per idle trial")
      ->capture_default_str();
  trc->add_option("--task-trials", tr->config.task_trials, "Mini-Chair episodes per cell")
      ->capture_default_str();
  trc->add_option("--task-time-limit", tr->config.task_time_limit_s,
                  "seconds per task episode (0: the task's)")
      ->capture_default_str();
  trc->add_option("--t-exec", tr->config.t_exec, "T_a")->capture_default_str();
  trc->callback(
      [tr, trc] { run_study(*trc, *tr, run_transitions_study, write_transitions_report); });

  auto video = std::make_shared<StudyCli<SteeringVideoConfig>>();
  CLI::App* vc = cmd->add_subcommand(
      "steering-video",
      "An unsteered and a steered idle trial side by side (WebM), the particles drawn");
  vc->add_option("--policy", video->config.policy, "Mini-Chair run directory or checkpoint")
      ->required();
  vc->add_option("--basins", video->config.basins, "the policy's basins JSON")->required();
  vc->add_option("--out", video->out, "results folder")->required();
  CLI::Option* person = vc->add_option("--profile", video->config.profile, "collaborator profile")
                            ->capture_default_str();
  vc->add_option("--population", video->config.population,
                 "the person is the first of a population")
      ->excludes(person);
  vc->add_option("--seed", video->config.seed, "both trials' seed")->capture_default_str();
  vc->add_option("--particles", video->config.particles, "M")->capture_default_str();
  vc->add_option("--t-exec", video->config.t_exec, "T_a")->capture_default_str();
  vc->add_option("--speed", video->config.speed, "speed-up")->capture_default_str();
  vc->add_option("--duration", video->config.duration_s, "simulated seconds per trial")
      ->capture_default_str();
  vc->add_option("--width", video->config.width, "pixels of each half")->capture_default_str();
  vc->add_option("--height", video->config.height, "pixels")->capture_default_str();
  vc->add_option("--fps", video->config.fps, "frames per simulated second")->capture_default_str();
  vc->callback([video] {
    set_compute_threads(1);
    Progress progress("steering-video", 2);
    write_steering_video(video->config, video->out, [&](int done, int total) {
      progress.update(done, fmt::format("{} of {} trials filmed", done, total));
    });
    progress.finish();
    print_summary(video->out);
  });

  auto jerk = std::make_shared<StudyCli<JerkStudyConfig>>();
  CLI::App* jc = cmd->add_subcommand("jerk", "Hand-overs per T_a: per-timestep jerk (box, KDE)");
  jc->add_option("--policy", jerk->config.policy, "Mini-Chair run directory or checkpoint")
      ->required();
  add_common_options(*jc, *jerk);
  jc->add_option("--t-exec", jerk->config.t_exec, "T_a values")
      ->delimiter(',')
      ->capture_default_str();
  jc->add_option("--conditions", jerk->config.condition, "base, speed, speed+steer+pull, ...")
      ->capture_default_str();
  jc->add_option("--episodes,--handovers", jerk->config.handovers, "hand-overs per T_a")
      ->capture_default_str();
  jc->add_option("--duration", jerk->config.duration_s, "most simulated seconds per hand-over")
      ->capture_default_str();
  jc->add_flag("--align,!--no-align", jerk->config.align,
               "chunk alignment (default on; off measures the chunk switches it removes)");
  jc->callback([jerk, jc] { run_study(*jc, *jerk, run_jerk_study, write_jerk_report); });

  auto models = std::make_shared<StudyCli<ModelsSpeedConfig>>();
  CLI::App* mc = cmd->add_subcommand("models-speed",
                                     "Each policy on its task at base and sped-up rates (Table 1)");
  mc->add_option("--policy", models->config.policies, "run directories, e.g. dit-aa,flow-aa")
      ->delimiter(',')
      ->required();
  add_common_options(*mc, *models);
  mc->add_option("--conditions", models->config.conditions, "e.g. base,speed")
      ->delimiter(',')
      ->capture_default_str();
  mc->add_option("--episodes", models->config.episodes, "rollouts per policy and condition")
      ->capture_default_str();
  mc->add_option("--t-exec", models->config.t_exec, "T_a")->capture_default_str();
  mc->add_option("--duration", models->config.duration_s, "seconds per rollout (0: the task's)")
      ->capture_default_str();
  mc->callback(
      [models, mc] { run_study(*mc, *models, run_models_speed_study, write_models_speed_report); });

  auto budget = std::make_shared<StudyCli<DataBudgetConfig>>();
  CLI::App* bc = cmd->add_subcommand(
      "data-budget", "Policies trained on more or fewer demos: hand-over vs manipulation errors");
  bc->add_option("--policy", budget->config.policies, "run directories, one per budget")
      ->delimiter(',')
      ->required();
  add_common_options(*bc, *budget);
  bc->add_option("--conditions", budget->config.condition, "e.g. speed")->capture_default_str();
  bc->add_option("--episodes", budget->config.episodes, "rollouts per policy")
      ->capture_default_str();
  bc->add_option("--t-exec", budget->config.t_exec, "T_a")->capture_default_str();
  bc->add_option("--duration", budget->config.duration_s, "seconds per rollout (0: the task's)")
      ->capture_default_str();
  bc->callback(
      [budget, bc] { run_study(*bc, *budget, run_data_budget_study, write_data_budget_report); });

  auto people = std::make_shared<StudyCli<PeopleStudyConfig>>();
  CLI::App* pc = cmd->add_subcommand(
      "people", "Policies trained on more or fewer people, rolled out with the same new people");
  pc->add_option("--policy", people->config.policies, "run directories, one per training set")
      ->delimiter(',')
      ->required();
  pc->add_option("--labels", people->config.labels, "a name per policy, e.g. 3-people,population")
      ->delimiter(',');
  add_common_options(*pc, *people);
  pc->get_option("--population")->default_str(people->config.population);
  pc->add_option("--conditions", people->config.condition, "e.g. base")->capture_default_str();
  pc->add_option("--episodes", people->config.episodes, "rollouts per policy, a new person each")
      ->capture_default_str();
  pc->add_option("--t-exec", people->config.t_exec, "T_a")->capture_default_str();
  pc->add_option("--duration", people->config.duration_s, "seconds per rollout (0: the task's)")
      ->capture_default_str();
  pc->callback(
      [people, pc] { run_study(*pc, *people, run_people_study, write_people_study_report); });

  auto users = std::make_shared<StudyCli<UserStudyConfig>>();
  CLI::App* uc = cmd->add_subcommand("user-study",
                                     "Simulated participants, two configurations, paired t-tests");
  uc->add_option("--policy", users->config.policy, "run directory or checkpoint")->required();
  add_common_options(*uc, *users);
  uc->add_option("--t-exec", users->config.t_exec, "T_a of configurations A and B")
      ->delimiter(',')
      ->capture_default_str();
  uc->add_option("--conditions", users->config.conditions, "conditions of A and B")
      ->delimiter(',')
      ->capture_default_str();
  uc->add_option("--participants,--trials", users->config.participants, "participants")
      ->capture_default_str();
  uc->add_option("--practice", users->config.practice,
                 "work-time factor of a participant's second session")
      ->capture_default_str();
  uc->add_option("--duration", users->config.duration_s, "seconds per session (0: the task's)")
      ->capture_default_str();
  uc->callback([users, uc] { run_study(*uc, *users, run_user_study, write_user_study_report); });

  auto merge_out = std::make_shared<std::string>();
  auto parts = std::make_shared<std::vector<std::string>>();
  CLI::App* merge = cmd->add_subcommand("merge", "Merge the shards of a study into one report");
  merge->add_option("--out", *merge_out, "results folder")->required();
  merge->add_option("shards", *parts, "the shards' results folders")->required();
  merge->callback([merge_out, parts] {
    merge_study_shards(*merge_out,
                       std::vector<std::filesystem::path>(parts->begin(), parts->end()));
    print_summary(*merge_out);
  });
}

}  // namespace tandem::cli
