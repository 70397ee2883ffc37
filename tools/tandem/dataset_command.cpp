#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/data/leakage.hpp"

namespace tandem::cli {

namespace {

struct InfoOptions {
  std::string file;
  int t_pred = 16;
  double policy_hz = 10.0;
};

std::string name_of(const std::map<std::string, int>& codes, int code) {
  for (const auto& [name, c] : codes) {
    if (c == code) return name;
  }
  return fmt::format("code {}", code);
}

// dataset frames per policy step (2: 20 Hz recordings at 10 Hz)
int window_stride(const DatasetInfo& info, double policy_hz) {
  return std::max(1, static_cast<int>(std::lround(info.fps / policy_hz)));
}

// the robot waits at home (for intent, or the person's step) and at the pre-hand-over pose
std::vector<std::int32_t> waiting_codes(const DatasetInfo& info) {
  std::vector<std::int32_t> waiting;
  for (const char* name : {"home", "wait"}) {
    const auto it = info.robot_phase_codes.find(name);
    if (it != info.robot_phase_codes.end()) waiting.push_back(it->second);
  }
  return waiting;
}

void run_leakage(const InfoOptions& o) {
  const Dataset dataset(o.file);
  const DatasetInfo& info = dataset.info();
  const std::vector<std::int32_t> waiting = waiting_codes(info);
  if (waiting.empty()) {
    throw DataError(fmt::format(
        "{}: the file's robot phase codes name no 'home' or 'wait' phase, so no frame waits",
        o.file));
  }
  const int stride = window_stride(info, o.policy_hz);
  std::map<PhaseTransition, LeakageCount> by;
  for (const std::string& demo : dataset.demos()) {
    const EpisodeRecord e = dataset.read(demo);
    for (const auto& [t, count] :
         action_leakage_by_transition(e.robot_phase, waiting, stride, o.t_pred))
      by[t] += count;
  }
  fmt::print(
      "{}: action leakage at T_p = {}, {} Hz: waiting windows (the robot at home or at the "
      "pre-hand-over pose) whose chunk crosses the transition that ends the wait\n",
      o.file, o.t_pred, o.policy_hz);
  fmt::print("{:<28} {:>8} {:>8} {:>8}\n", "transition", "waiting", "leaking", "share");
  LeakageCount total;
  for (const auto& [t, count] : by) {
    const std::string to =
        t.second == kEpisodeEnd ? "episode end" : name_of(info.robot_phase_codes, t.second);
    fmt::print("{:<28} {:>8} {:>8} {:>7.1f}%\n",
               name_of(info.robot_phase_codes, t.first) + " -> " + to, count.waiting_windows,
               count.leaking_windows, 100.0 * count.fraction());
    total += count;
  }
  fmt::print("{:<28} {:>8} {:>8} {:>7.1f}%\n", "all", total.waiting_windows, total.leaking_windows,
             100.0 * total.fraction());
}

void run_info(const InfoOptions& o) {
  const Dataset dataset(o.file);
  const DatasetInfo& info = dataset.info();
  const int stride = window_stride(info, o.policy_hz);
  fmt::print("{}: task {}, {} episodes at {} Hz\n", o.file, info.task, dataset.demos().size(),
             info.fps);
  if (dataset.has_masks()) {
    fmt::print("  train {}  valid {}\n", dataset.mask("train").size(),
               dataset.mask("valid").size());
  } else {
    fmt::print("  no /mask (not closed: a .partial recording?)\n");
  }
  double total = 0.0;
  double shortest = 1e300;
  double longest = 0.0;
  int successes = 0;
  std::map<int, int> phase_frames;
  std::map<int, int> robot_frames;
  std::map<std::string, int> events;
  LeakageCount leakage;
  const std::vector<std::int32_t> waiting = waiting_codes(info);
  std::size_t frames = 0;
  for (const std::string& demo : dataset.demos()) {
    const EpisodeRecord e = dataset.read(demo);
    const double duration = e.timestamps.empty() ? 0.0 : e.timestamps.back() + 1.0 / info.fps;
    total += duration;
    shortest = std::min(shortest, duration);
    longest = std::max(longest, duration);
    successes += e.success ? 1 : 0;
    for (int p : e.phase) ++phase_frames[p];
    for (int p : e.robot_phase) ++robot_frames[p];
    frames += e.size();
    const nlohmann::json labelled = nlohmann::json::parse(e.events_json, nullptr, false);
    if (!labelled.is_array()) {
      throw DataError(
          fmt::format("{}: /data/{}/events is not a JSON list of events", o.file, demo));
    }
    for (const nlohmann::json& ev : labelled) {
      if (!ev.is_object() || !ev.contains("kind") || !ev["kind"].is_string()) {
        throw DataError(
            fmt::format("{}: /data/{}/events: every event must be an object with a string 'kind'",
                        o.file, demo));
      }
      ++events[ev["kind"].get<std::string>()];
    }
    if (!waiting.empty()) leakage += action_leakage(e.robot_phase, waiting, stride, o.t_pred);
  }
  const std::size_t n = dataset.demos().size();
  if (n == 0) return;
  fmt::print("  duration: mean {:.1f} s, min {:.1f} s, max {:.1f} s, total {:.1f} min\n", total / n,
             shortest, longest, total / 60.0);
  fmt::print("  successful: {} of {}\n", successes, n);
  fmt::print("  collaborator phases (share of frames):");
  for (const auto& [code, count] : phase_frames) {
    fmt::print(" {} {:.1f}%", name_of(info.phase_codes, code), 100.0 * count / frames);
  }
  fmt::print("\n  robot phases (share of frames):");
  for (const auto& [code, count] : robot_frames) {
    fmt::print(" {} {:.1f}%", name_of(info.robot_phase_codes, code), 100.0 * count / frames);
  }
  fmt::print("\n  events:");
  for (const auto& [kind, count] : events) fmt::print(" {} {}", kind, count);
  fmt::print("\n");
  if (waiting.empty()) {
    fmt::print("  action leakage: the file names no 'home' or 'wait' robot phase\n");
  } else {
    fmt::print(
        "  action leakage (T_p = {} at {} Hz): {} of {} waiting windows (robot at home or at the "
        "pre-hand-over pose) ({:.1f} %) contain motion that followed the signal\n",
        o.t_pred, o.policy_hz, leakage.leaking_windows, leakage.waiting_windows,
        100.0 * leakage.fraction());
  }
}

struct MergeCommandOptions {
  std::vector<std::string> inputs;
  std::string out;
  MergeOptions merge;
};

void run_merge(const MergeCommandOptions& o) {
  const std::vector<std::filesystem::path> inputs(o.inputs.begin(), o.inputs.end());
  Progress progress("merging", 0);
  MergeOptions options = o.merge;
  int read = 0;
  options.on_demo = [&](int done, int total) {
    progress.set_total(total);
    progress.update(done);
    read = total;
  };
  const int demos = merge_datasets(inputs, o.out, options);
  progress.finish();
  const Dataset merged(o.out);
  fmt::print("{} demos from {} files ({} train, {} valid{}) -> {}\n", demos, inputs.size(),
             merged.mask("train").size(), merged.mask("valid").size(),
             o.merge.successful_only ? fmt::format("; {} not completed, left out", read - demos)
                                     : std::string(),
             o.out);
}

}  // namespace

void add_dataset_command(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("dataset", "Inspect or merge dataset files");
  cmd->require_subcommand(1);
  // both subcommands read a file and cut it into training windows
  const auto add = [cmd](const char* name, const char* help, void (*run)(const InfoOptions&)) {
    auto options = std::make_shared<InfoOptions>();
    CLI::App* sub = cmd->add_subcommand(name, help);
    sub->add_option("file", options->file, "dataset (.h5)")->required();
    sub->add_option("--t-pred", options->t_pred, "chunk length T_p for the leakage figure")
        ->check(CLI::PositiveNumber)
        ->capture_default_str();
    sub->add_option("--policy-hz", options->policy_hz, "rate of the training windows")
        ->check(CLI::PositiveNumber)
        ->capture_default_str();
    sub->callback([options, run] { run(*options); });
  };
  add("info", "Episodes, durations, phases and action leakage", run_info);
  add("leakage", "Share of waiting windows whose chunk crosses the next transition, by type",
      run_leakage);
  auto merge = std::make_shared<MergeCommandOptions>();
  CLI::App* sub = cmd->add_subcommand(
      "merge", "Join recordings made in parallel into one dataset; every demo keeps its mask");
  sub->add_option("inputs", merge->inputs, "datasets (.h5), in the order their demos are wanted")
      ->required()
      ->check(CLI::ExistingFile);
  sub->add_option("--out", merge->out, "the merged dataset (.h5)")->required();
  sub->add_flag("--overwrite", merge->merge.overwrite, "replace an existing --out file");
  sub->add_flag("--successful-only", merge->merge.successful_only,
                "leave out the demos whose episode did not complete (e.g. perturbed demos)");
  sub->callback([merge] { run_merge(*merge); });
}

}  // namespace tandem::cli
