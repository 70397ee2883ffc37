#include <fmt/format.h>
#include <fmt/ranges.h>

#include <fstream>
#include <regex>
#include <thread>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/study/data_budget_study.hpp"
#include "tandem/study/false_commitment_study.hpp"
#include "tandem/study/jerk_study.hpp"
#include "tandem/study/models_speed_study.hpp"
#include "tandem/study/user_study.hpp"

namespace tandem::cli {

namespace {

struct StudyOptions {
  FalseCommitmentConfig study;
  std::string out;
  std::string shard = "0/1";
};

void parse_shard(const std::string& text, FalseCommitmentConfig& c) {
  static const std::regex pattern(R"(^(\d+)/(\d+)$)");
  std::smatch m;
  if (!std::regex_match(text, m, pattern))
    throw ConfigError(fmt::format("--shard \"{}\" must be i/n, e.g. 0/4", text));
  c.shard_index = std::stoi(m[1].str());
  c.shard_count = std::stoi(m[2].str());
}

void print_summary(const std::filesystem::path& dir) {
  std::ifstream in(dir / "summary.md");
  fmt::print("{}\nreport: {}\n", std::string(std::istreambuf_iterator<char>(in), {}),
             (dir / "index.html").string());
}

void run_false_commitments(StudyOptions& o) {
  parse_shard(o.shard, o.study);
  set_compute_threads(1);  // one torch thread per trial; trials run in parallel instead
  Progress progress("false-commitments", static_cast<int>(false_commitment_trials(o.study).size()));
  fmt::print("false-commitments: T_a {}, {}, {} trials of {} s, speed {}, shard {}\n",
             fmt::join(o.study.t_exec, ","), fmt::join(o.study.conditions, ","), o.study.trials,
             o.study.duration_s, o.study.speed, o.shard);
  const std::vector<IdleTrialResult> trials =
      run_false_commitment_study(o.study, [&](int done, int total) {
        progress.update(done, fmt::format("{} of {} idle trials", done, total));
      });
  progress.finish();
  write_false_commitment_report(o.out, trials);
  print_summary(o.out);
}

// the options every study has, for any study config with these fields
template <class Config>
void add_common_options(CLI::App& cmd, Config& c, std::string& out) {
  c.jobs = std::max(1U, std::thread::hardware_concurrency());
  cmd.add_option("--basins", c.basins, "basins JSON (steered or pulled conditions)");
  cmd.add_option("--out", out, "results folder")->required();
  cmd.add_option("--speed", c.speed, "the speed-up of \"speed\" conditions")->capture_default_str();
  cmd.add_option("--profile", c.profile, "collaborator profile")->capture_default_str();
  cmd.add_option("--seed", c.seed, "first seed")->capture_default_str();
  cmd.add_option("--particles", c.particles, "M for steering")->capture_default_str();
  cmd.add_option("--jobs", c.jobs, "trials in parallel (default: all cores)")
      ->capture_default_str();
}

// runs a study with a progress bar, writes its report and prints its summary
template <class Config, class Run, class Write>
void run_study(const char* name, const Config& c, const std::string& out, Run run, Write write) {
  set_compute_threads(1);  // one torch thread per trial; trials run in parallel instead
  Progress progress(name, 1);
  const auto rows = run(c, [&](int done, int total) {
    progress.set_total(total);
    progress.update(done, fmt::format("{} of {} rollouts", done, total));
  });
  progress.finish();
  write(out, rows);
  print_summary(out);
}

}  // namespace

void add_study_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("study", "Closed-loop studies that reproduce the paper");
  cmd->require_subcommand(1);
  auto o = std::make_shared<StudyOptions>();
  CLI::App* fc = cmd->add_subcommand(
      "false-commitments", "Idle trials at the pre-hand-over boundary: drift, false commitments");
  fc->add_option("--policy", o->study.policy, "run directory or checkpoint")->required();
  add_common_options(*fc, o->study, o->out);
  fc->add_option("--t-exec", o->study.t_exec, "T_a values, e.g. 4,16")
      ->delimiter(',')
      ->capture_default_str();
  fc->add_option("--conditions", o->study.conditions,
                 "speed, speed+pull, speed+steer, speed+steer+pull")
      ->delimiter(',')
      ->capture_default_str();
  fc->add_option("--trials", o->study.trials, "idle trials per cell")->capture_default_str();
  fc->add_option("--duration", o->study.duration_s, "simulated seconds per trial")
      ->capture_default_str();
  fc->add_option("--shard", o->shard, "run shard i of n (then `tandem study merge`)")
      ->capture_default_str();
  fc->callback([o] { run_false_commitments(*o); });

  auto jerk = std::make_shared<std::pair<JerkStudyConfig, std::string>>();
  CLI::App* jc = cmd->add_subcommand("jerk", "Hand-overs per T_a: per-timestep jerk (box, KDE)");
  jc->add_option("--policy", jerk->first.policy, "Mini-Chair run directory or checkpoint")
      ->required();
  add_common_options(*jc, jerk->first, jerk->second);
  jc->add_option("--t-exec", jerk->first.t_exec, "T_a values")
      ->delimiter(',')
      ->capture_default_str();
  jc->add_option("--conditions", jerk->first.condition, "base, speed, speed+steer+pull, ...")
      ->capture_default_str();
  jc->add_option("--episodes,--handovers", jerk->first.handovers, "hand-overs per T_a")
      ->capture_default_str();
  jc->add_option("--duration", jerk->first.duration_s, "most simulated seconds per hand-over")
      ->capture_default_str();
  jc->callback(
      [jerk] { run_study("jerk", jerk->first, jerk->second, run_jerk_study, write_jerk_report); });

  auto models = std::make_shared<std::pair<ModelsSpeedConfig, std::string>>();
  CLI::App* mc = cmd->add_subcommand("models-speed",
                                     "Each policy on its task at base and sped-up rates (Table 1)");
  mc->add_option("--policy", models->first.policies, "run directories, e.g. dit-aa,flow-aa")
      ->delimiter(',')
      ->required();
  add_common_options(*mc, models->first, models->second);
  mc->add_option("--conditions", models->first.conditions, "e.g. base,speed")
      ->delimiter(',')
      ->capture_default_str();
  mc->add_option("--episodes", models->first.episodes, "rollouts per policy and condition")
      ->capture_default_str();
  mc->add_option("--t-exec", models->first.t_exec, "T_a")->capture_default_str();
  mc->add_option("--duration", models->first.duration_s, "seconds per rollout (0: the task's)")
      ->capture_default_str();
  mc->callback([models] {
    run_study("models-speed", models->first, models->second, run_models_speed_study,
              write_models_speed_report);
  });

  auto budget = std::make_shared<std::pair<DataBudgetConfig, std::string>>();
  CLI::App* bc = cmd->add_subcommand(
      "data-budget", "Policies trained on more or fewer demos: hand-over vs manipulation errors");
  bc->add_option("--policy", budget->first.policies, "run directories, one per budget")
      ->delimiter(',')
      ->required();
  add_common_options(*bc, budget->first, budget->second);
  bc->add_option("--conditions", budget->first.condition, "e.g. speed")->capture_default_str();
  bc->add_option("--episodes", budget->first.episodes, "rollouts per policy")
      ->capture_default_str();
  bc->add_option("--t-exec", budget->first.t_exec, "T_a")->capture_default_str();
  bc->add_option("--duration", budget->first.duration_s, "seconds per rollout (0: the task's)")
      ->capture_default_str();
  bc->callback([budget] {
    run_study("data-budget", budget->first, budget->second, run_data_budget_study,
              write_data_budget_report);
  });

  auto users = std::make_shared<std::pair<UserStudyConfig, std::string>>();
  CLI::App* uc = cmd->add_subcommand("user-study",
                                     "Simulated participants, two configurations, paired t-tests");
  uc->add_option("--policy", users->first.policy, "run directory or checkpoint")->required();
  add_common_options(*uc, users->first, users->second);
  uc->add_option("--t-exec", users->first.t_exec, "T_a of configurations A and B")
      ->delimiter(',')
      ->capture_default_str();
  uc->add_option("--conditions", users->first.conditions, "conditions of A and B")
      ->delimiter(',')
      ->capture_default_str();
  uc->add_option("--participants,--trials", users->first.participants, "participants")
      ->capture_default_str();
  uc->add_option("--practice", users->first.practice,
                 "work-time factor of a participant's second session")
      ->capture_default_str();
  uc->add_option("--duration", users->first.duration_s, "seconds per session (0: the task's)")
      ->capture_default_str();
  uc->callback([users] {
    run_study("user-study", users->first, users->second, run_user_study, write_user_study_report);
  });

  auto merge_out = std::make_shared<std::string>();
  auto parts = std::make_shared<std::vector<std::string>>();
  CLI::App* merge = cmd->add_subcommand("merge", "Merge the shards of a study into one report");
  merge->add_option("--out", *merge_out, "results folder")->required();
  merge->add_option("shards", *parts, "the shards' results folders")->required();
  merge->callback([merge_out, parts] {
    std::vector<IdleTrialResult> all;
    for (const std::string& part : *parts) {
      const auto trials = read_trials_csv(std::filesystem::path(part) / "trials.csv");
      all.insert(all.end(), trials.begin(), trials.end());
    }
    write_false_commitment_report(*merge_out, all);
    print_summary(*merge_out);
  });
}

}  // namespace tandem::cli
