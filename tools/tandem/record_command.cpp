#include <fmt/format.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <sstream>
#include <utility>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/sim/execution_noise.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/sim/recorder.hpp"
#include "tandem/sim/renderer.hpp"
#include "tandem/sim/teleoperator.hpp"

namespace tandem::cli {

namespace {

struct RecordOptions {
  std::string task = "mini-chair";
  int episodes = 0;
  std::string profiles = "train";
  std::string population;
  int people = 0;  ///< with a population: cycle through its first N people (0: a new one each)
  std::uint64_t seed = 0;
  std::string out;
  std::string cameras;
  int image_size = 96;
  bool idle = false;
  bool overwrite = false;
  sim::TeleoperatorConfig teleoperator;  ///< the expert (--unnoticed-misses, --takeback-misses)
  sim::ExecutionNoiseConfig execution;   ///< DART (--perturb-position, --perturb-reclose)
};

std::vector<std::string> split_list(const std::string& list) {
  std::vector<std::string> items;
  std::stringstream stream(list);
  std::string item;
  while (std::getline(stream, item, ',')) {
    if (!item.empty()) items.push_back(item);
  }
  return items;
}

void run_record(const RecordOptions& o) {
  // everything is checked before the output file exists, so a bad option leaves nothing behind
  if (o.episodes < 1) throw ConfigError(fmt::format("--episodes must be >= 1, got {}", o.episodes));
  std::optional<sim::Population> population;
  std::vector<sim::CollaboratorProfile> profiles;
  if (o.population.empty()) {
    profiles = sim::resolve_profiles(o.profiles);
  } else {
    population = sim::population_by_name(o.population);
  }
  if (o.people < 0) throw ConfigError(fmt::format("--people must be >= 0, got {}", o.people));
  if (o.people > 0 && !population) throw ConfigError("--people needs --population");
  for (const auto& [option, chance] :
       {std::pair{"--unnoticed-misses", o.teleoperator.unnoticed_miss_probability},
        std::pair{"--takeback-misses", o.teleoperator.takeback_miss_probability}}) {
    if (!(chance >= 0.0 && chance <= 1.0)) {
      throw ConfigError(fmt::format("{} must be a probability in [0, 1], got {}", option, chance));
    }
  }
  try {
    o.execution.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("--perturb-position / --perturb-reclose: {}", e.what()));
  }
  const std::vector<std::string> cameras = split_list(o.cameras);
  for (const std::string& c : cameras) {
    if (c != "scene" && c != "wrist") {
      throw ConfigError(fmt::format("--cameras: unknown camera '{}' (scene, wrist)", c));
    }
  }
  sim::EnvOptions env_options;
  env_options.task = o.task;
  env_options.idle = o.idle;
  env_options.image_width = env_options.image_height = o.image_size;
  env_options.validate();
  const std::filesystem::path out(o.out);
  if (out.has_parent_path() && !std::filesystem::is_directory(out.parent_path())) {
    throw DataError(
        fmt::format("{}: the folder {} does not exist", o.out, out.parent_path().string()));
  }

  DatasetInfo info = sim::dataset_info(env_options);
  info.robot_phase_codes = sim::teleoperator_phase_codes();
  DatasetWriter writer(out, info, o.overwrite);

  sim::Env env(env_options);
  std::unique_ptr<sim::Renderer> renderer;
  if (!cameras.empty()) renderer = std::make_unique<sim::Renderer>(env.scene());
  Progress progress("recording", o.episodes);
  int successes = 0;
  double simulated = 0.0;
  for (int e = 0; e < o.episodes; ++e) {
    // a population gives every episode a new person; profiles take turns
    const sim::CollaboratorProfile profile =
        population ? population->person(o.people > 0 ? e % o.people : e, o.seed)
                   : profiles[static_cast<std::size_t>(e) % profiles.size()];
    const std::uint64_t seed = o.seed * 1000003ULL + static_cast<std::uint64_t>(e);
    // the perturbation's own stream: recordings without it draw exactly what they did before
    std::optional<sim::ExecutionNoise> execution;
    if (o.execution.active()) execution.emplace(o.execution, seed + 104729);
    const EpisodeRecord record = sim::record_episode(
        env, seed, sim::teleoperator_driver(env, seed + 7919, o.teleoperator), renderer.get(),
        cameras, {.profile = profile, .idle = {}}, execution ? &*execution : nullptr);
    writer.append(record);
    successes += record.success ? 1 : 0;
    simulated += record.timestamps.empty() ? 0.0 : record.timestamps.back();
    progress.update(e + 1, fmt::format("{} ok", successes));
  }
  progress.finish();
  writer.close();
  fmt::print("{} episodes ({} successful, {:.1f} simulated minutes) -> {}\n", o.episodes, successes,
             simulated / 60.0, o.out);
}

}  // namespace

void add_record_command(CLI::App& app) {
  auto options = std::make_shared<RecordOptions>();
  CLI::App* cmd = app.add_subcommand("record", "Record teleoperated demonstrations to HDF5");
  cmd->add_option("--task", options->task, "mini-chair (abstract-assembly, radio: later)")
      ->capture_default_str();
  cmd->add_option("--episodes", options->episodes, "number of episodes")->required();
  CLI::Option* profiles =
      cmd->add_option(
             "--profiles", options->profiles,
             "collaborator profiles: names or the groups train / held-out, comma-separated")
          ->capture_default_str();
  cmd->add_option("--population", options->population,
                  "a new person per episode from a population: demonstrators, new-inside, "
                  "new-outside or a population file (.yaml)")
      ->excludes(profiles);
  cmd->add_option("--people", options->people,
                  "with --population: N demonstrators, episode e by person e mod N (default: a "
                  "new person every episode)");
  cmd->add_option("--seed", options->seed, "base seed")->capture_default_str();
  cmd->add_option("--out", options->out, "dataset file (.h5)")->required();
  cmd->add_flag("--overwrite", options->overwrite,
                "replace an existing --out file (and an interrupted <out>.partial)");
  cmd->add_option("--cameras", options->cameras, "cameras to record: scene,wrist (default none)");
  cmd->add_option("--image-size", options->image_size, "camera resolution (square)")
      ->capture_default_str();
  cmd->add_flag("--idle", options->idle, "idle trials: robot waits holding the tool, person idle");
  cmd->add_option("--unnoticed-misses", options->teleoperator.unnoticed_miss_probability,
                  "chance per pick of an item to hand over that the grasp misses unnoticed until "
                  "the waiting pose, then goes back for it (recovery demos)")
      ->capture_default_str();
  cmd->add_option("--takeback-misses", options->teleoperator.takeback_miss_probability,
                  "chance per take-back that the first grasp closes on nothing above and beside "
                  "the tool the person holds out, then grasps again (recovery demos)")
      ->capture_default_str();
  cmd->add_option("--perturb-position", options->execution.position_sd,
                  "perturbed demos (DART): the robot executes the teleoperator's targets plus a "
                  "drifting offset of this standard deviation (m; z half of it, correlation time "
                  "1 s) while the dataset records the targets themselves")
      ->capture_default_str();
  cmd->add_option("--perturb-reclose", options->execution.reclose_probability,
                  "perturbed demos (DART): chance per release into the person's hand that the "
                  "gripper closes again for 0.3-1 s while the dataset records it open")
      ->capture_default_str();
  cmd->callback([options] { run_record(*options); });
}

}  // namespace tandem::cli
