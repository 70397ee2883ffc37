#include <fmt/format.h>

#include <iostream>

#include "commands.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/policy.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/steering/fk_steering.hpp"

namespace tandem::cli {

void add_sample_command(CLI::App& app) {
  struct Options {
    std::string policy;
    std::string dataset;
    int index = 0;
    int particles = 16;
    std::string basins;
    bool pull = false;
    std::uint64_t seed = 0;
    int threads = 1;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd =
      app.add_subcommand("sample", "Sample one action chunk for a dataset window (CSV)");
  cmd->add_option("--policy", o->policy, "run directory or checkpoint")->required();
  cmd->add_option("--dataset", o->dataset, "dataset (.h5) whose windows to read")->required();
  cmd->add_option("--index", o->index, "window index over all demos in order (10 Hz frames)")
      ->required();
  cmd->add_option("--particles", o->particles, "M, with --steer")->capture_default_str();
  cmd->add_option("--steer", o->basins, "steer with FK resampling toward these basins (JSON)");
  cmd->add_flag("--pull", o->pull, "apply the basin pull (with --steer)");
  cmd->add_option("--seed", o->seed, "sampling seed")->capture_default_str();
  cmd->add_option("--threads", o->threads, "torch intra-op threads")->capture_default_str();
  cmd->callback([o] {
    set_compute_threads(o->threads);
    const Policy policy = Policy::load(o->policy);
    const Dataset dataset(o->dataset);
    const WindowSet windows =
        make_windows(dataset, dataset.demos(), policy.config().window, o->dataset,
                     std::size_t{16} << 20);  // one window's frames are read, not every demo's
    const PolicyObservation obs =
        window_observation(windows, o->index, policy.config().window.image_keys);
    const auto sampler = policy.bind(obs);
    Rng rng(o->seed);
    ActionChunk chunk;
    if (o->basins.empty()) {
      if (o->pull) throw ConfigError("--pull needs --steer basins.json");
      chunk = sample_base(*sampler, rng);
    } else {
      SteeringConfig steering;
      steering.particles = o->particles;
      steering.pull = o->pull;
      chunk =
          FkSteering(Basins::load(o->basins), steering).sample(*sampler, obs.reference, rng).chunk;
    }
    const bool delta = policy.mask().position_is_delta();
    std::cout << (delta ? "dx,dy,dz" : "x,y,z") << ",qx,qy,qz,qw,g" << (delta ? ",x,y,z" : "")
              << "\n";
    for (Eigen::Index h = 0; h < chunk.rows(); ++h) {
      std::string line;
      for (int c = 0; c < kStateDim; ++c)
        line += fmt::format("{}{:.9g}", c ? "," : "", chunk(h, c));
      if (delta) {
        const Eigen::Vector3d p =
            absolute_position(chunk, static_cast<int>(h), policy.mask(), obs.reference);
        line += fmt::format(",{:.9g},{:.9g},{:.9g}", p.x(), p.y(), p.z());
      }
      std::cout << line << "\n";
    }
  });
}

}  // namespace tandem::cli
