#include <fmt/format.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/sim/env.hpp"
#include "tandem/sim/renderer.hpp"

namespace tandem::cli {

namespace {

struct RenderOptions {
  std::string dataset;
  int episode = 0;
  std::string out;
  std::string camera = "scene";
  int image_size = 240;
  int every = 1;
};

void run_render(const RenderOptions& o) {
  const Dataset dataset(o.dataset);
  const std::string demo = fmt::format("demo_{}", o.episode);
  if (o.episode < 0 || o.episode >= static_cast<int>(dataset.demos().size())) {
    throw ConfigError(fmt::format("--episode {}: {} holds episodes 0..{}", o.episode, o.dataset,
                                  static_cast<int>(dataset.demos().size()) - 1));
  }
  const EpisodeRecord e = dataset.read(demo);
  // replay the recorded actions in the same simulator: it is deterministic for a seed
  sim::EnvOptions options;
  try {
    const nlohmann::json config = nlohmann::json::parse(dataset.info().env_config_json);
    options.task = config.value("task", dataset.info().task);
    options.idle = config.value("idle", false);
    options.control_hz = config.value("control_hz", dataset.info().fps);
    options.time_limit = config.value("time_limit", 0.0);
  } catch (const nlohmann::json::exception& error) {
    throw DataError(fmt::format("{}: /data attribute env_args is not the simulator's settings: {}",
                                o.dataset, error.what()));
  }
  options.profile = sim::recorded_profile(e.profile, e.collaborator_json,
                                          fmt::format("{}: /data/demo_{}", o.dataset, o.episode));
  options.image_width = options.image_height = o.image_size;
  sim::Env env(options);
  sim::Renderer renderer(env.scene());
  env.reset(e.seed);
  const std::filesystem::path out(o.out);
  std::vector<Image> frames;
  Progress progress("rendering", static_cast<int>(e.size()));
  double deviation = 0.0;
  const auto eef = e.obs.find("eef_pos");
  if (eef == e.obs.end() || eef->second.cols() != 3) {
    throw DataError(
        fmt::format("{}: /data/{}/obs/eef_pos (N x 3) is missing; the replay is "
                    "checked against it",
                    o.dataset, demo));
  }
  const FrameMatrix& recorded = eef->second;
  for (std::size_t i = 0; i < e.size(); ++i) {
    const Eigen::Vector3d now = env.observe().robot.pose.position;
    deviation = std::max(
        deviation,
        (now - recorded.row(static_cast<Eigen::Index>(i)).transpose().cast<double>()).norm());
    if (i % static_cast<std::size_t>(o.every) == 0) {
      Image image = renderer.render(env, o.camera);
      sim::write_png(out / fmt::format("frame_{:05d}.png", i), image);
      frames.push_back(std::move(image));
    }
    (void)env.step(e.actions.row(static_cast<Eigen::Index>(i)).transpose().cast<double>());
    progress.update(static_cast<int>(i + 1));
  }
  progress.finish();
  std::vector<Image> sheet;
  const std::size_t tiles = std::min<std::size_t>(16, frames.size());
  for (std::size_t k = 0; k < tiles; ++k) sheet.push_back(frames[k * frames.size() / tiles]);
  sim::write_png(out / "contact_sheet.png", sim::contact_sheet(sheet, 4));
  fmt::print("{} frames of {} ({} camera) -> {}; contact sheet {}\n", frames.size(), demo, o.camera,
             o.out, (out / "contact_sheet.png").string());
  if (deviation > 1e-3) {
    fmt::print(
        "warning: the replay drifted {:.4f} m from the recorded end-effector path (was the "
        "file recorded by another tandem build?)\n",
        deviation);
  }
  if (std::system("command -v ffmpeg > /dev/null 2>&1") == 0) {
    const std::string video = (out / "episode.mp4").string();
    const std::string command = fmt::format(
        "ffmpeg -loglevel error -y -framerate {} -i '{}/frame_%05d.png' -pix_fmt yuv420p '{}'",
        options.control_hz / o.every, o.out, video);
    if (std::system(command.c_str()) == 0) fmt::print("video {}\n", video);
  }
}

}  // namespace

void add_render_command(CLI::App& app) {
  auto options = std::make_shared<RenderOptions>();
  CLI::App* cmd = app.add_subcommand("render", "Render a recorded episode as PNG frames");
  cmd->add_option("--dataset", options->dataset, "dataset (.h5)")->required();
  cmd->add_option("--episode", options->episode, "episode number")->capture_default_str();
  cmd->add_option("--out", options->out, "folder for the frames")->required();
  cmd->add_option("--camera", options->camera, "scene or wrist")->capture_default_str();
  cmd->add_option("--image-size", options->image_size, "pixels (square)")->capture_default_str();
  cmd->add_option("--every", options->every, "render every n-th frame")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->callback([options] { run_render(*options); });
}

}  // namespace tandem::cli
