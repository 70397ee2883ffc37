#include "tandem/study/rollout.hpp"

#include <fmt/format.h>

#include <cmath>

#include "tandem/core/error.hpp"
#include "tandem/sim/recorder.hpp"
#include "tandem/study/sim_robot.hpp"

namespace tandem {

Eigen::MatrixXd RolloutEpisode::executed_positions() const {
  Eigen::MatrixXd p(static_cast<Eigen::Index>(executed.size()), 3);
  for (std::size_t k = 0; k < executed.size(); ++k)
    p.row(static_cast<Eigen::Index>(k)) = executed[k].head<3>().transpose();
  return p;
}

void RolloutConfig::validate() const {
  env.validate();
  if (stop_after_steps < 0) {
    throw ConfigError(
        fmt::format("rollout.stop_after_steps must be >= 0, got {}", stop_after_steps));
  }
  if (ticks_per_action < 1) {
    throw ConfigError(
        fmt::format("rollout.ticks_per_action must be >= 1, got {}", ticks_per_action));
  }
  controller().validate();
}

ControllerConfig RolloutConfig::controller() const {
  return {.executor = executor,
          .limits = limits,
          .inference = InferenceThread::kInline,
          .observations_per_command = ticks_per_action,
          .history_s = history_s};
}

namespace {

const std::map<std::string, Image> kNoImages;

sim::EnvOptions env_options(const RolloutConfig& c, const ChunkPolicy& policy) {
  sim::EnvOptions o = with_camera_size(c.env, policy.cameras());
  o.control_hz = c.ticks_per_action * c.executor.speed * c.executor.policy_rate_hz;
  return o;
}

}  // namespace

Rollout::Rollout(const RolloutConfig& config, ChunkPolicy& policy)
    : config_(config), policy_(policy), env_((config_.validate(), env_options(config_, policy))) {
  if (policy_.horizon() < config_.executor.t_pred) {
    throw ConfigError(
        fmt::format("rollout: the policy predicts {} actions, the executor needs T_p = {}",
                    policy_.horizon(), config_.executor.t_pred));
  }
}

RolloutEpisode Rollout::run(std::uint64_t seed, Rng& rng,
                            const std::function<void(double)>& on_step,
                            const sim::ResetOptions& reset) {
  RolloutEpisode out;
  SimRobot robot(env_, {.defer_rendering = config_.defer_rendering,
                        .stop_after_steps = config_.stop_after_steps});
  robot.start(seed, reset);
  sim::EpisodeBuilder builder(env_, seed);
  robot.on_step([&](const sim::StepResult& r) {
    builder.add_events(r.events);
    for (const sim::Event& e : r.events) {
      if (e.kind == sim::EventKind::kReset) ++out.resets;
    }
    if (on_step) on_step(r.observation.time);
  });
  Controller controller(config_.controller(), policy_, robot, rng);
  controller.reset();
  controller.run([&](const ControlTick& t) {
    if (t.command_tick) {
      out.executed.push_back(t.command);
      out.executed_time.push_back(robot.observation().time);  // the physics' clock, as the frames
    }
    builder.add_frame(robot.observation(), t.frame.features, t.command, t.chunk,
                      config_.record_images ? robot.views() : kNoImages);
    const auto info = [&](const char* key, double value) {
      builder.add_info(key, Eigen::VectorXf::Constant(1, static_cast<float>(value)));
    };
    info("reward", t.decision.reward);
    info("active_basin", t.decision.active_basin);
    info("pull_weight", t.decision.pull_weight);
    return true;
  });
  out.chunks = controller.stats().chunks;
  out.policy_wall_s = controller.stats().policy_wall_s();
  out.simulator_wall_s = robot.simulator_wall_s();
  out.images_rendered = robot.images_rendered();
  out.record = builder.finish();
  out.stats = env_.stats();
  return out;
}

}  // namespace tandem
