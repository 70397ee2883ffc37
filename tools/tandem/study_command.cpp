#include <fmt/format.h>
#include <fmt/ranges.h>

#include <fstream>
#include <regex>
#include <thread>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/study/false_commitment_study.hpp"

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

}  // namespace

void add_study_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("study", "Closed-loop studies that reproduce the paper");
  cmd->require_subcommand(1);
  auto o = std::make_shared<StudyOptions>();
  o->study.jobs = std::max(1U, std::thread::hardware_concurrency());
  CLI::App* fc = cmd->add_subcommand(
      "false-commitments", "Idle trials at the pre-hand-over boundary: drift, false commitments");
  fc->add_option("--policy", o->study.policy, "run directory or checkpoint")->required();
  fc->add_option("--basins", o->study.basins, "basins JSON (steer and pull conditions)");
  fc->add_option("--out", o->out, "results folder")->required();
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
  fc->add_option("--speed", o->study.speed, "execution rate / demonstration rate")
      ->capture_default_str();
  fc->add_option("--profile", o->study.profile, "collaborator profile")->capture_default_str();
  fc->add_option("--seed", o->study.seed, "trial k uses seed + k in every cell")
      ->capture_default_str();
  fc->add_option("--particles", o->study.particles, "M for steering")->capture_default_str();
  fc->add_option("--jobs", o->study.jobs, "trials in parallel (default: all cores)")
      ->capture_default_str();
  fc->add_option("--shard", o->shard, "run shard i of n (then `tandem study merge`)")
      ->capture_default_str();
  fc->callback([o] { run_false_commitments(*o); });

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
