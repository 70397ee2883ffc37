#include "tandem/study/rollout.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "tandem/core/error.hpp"
#include "tandem/sim/recorder.hpp"

namespace tandem {

void RolloutConfig::validate() const {
  env.validate();
  executor.validate();
  limits.validate();
  if (ticks_per_action < 1) {
    throw ConfigError(
        fmt::format("rollout.ticks_per_action must be >= 1, got {}", ticks_per_action));
  }
  if (stop_after_steps < 0) {
    throw ConfigError(
        fmt::format("rollout.stop_after_steps must be >= 0, got {}", stop_after_steps));
  }
  if (!std::isfinite(history_s) || history_s < 0) {
    throw ConfigError(fmt::format("rollout.history_s must be >= 0, got {}", history_s));
  }
}

namespace {

sim::EnvOptions env_options(const RolloutConfig& c) {
  sim::EnvOptions o = c.env;
  o.control_hz = c.ticks_per_action * c.executor.speed * c.executor.policy_rate_hz;
  return o;
}

}  // namespace

Rollout::Rollout(const RolloutConfig& config, ChunkPolicy& policy)
    : config_(config), policy_(policy), env_((config_.validate(), env_options(config_))) {
  if (policy_.horizon() < config_.executor.t_pred) {
    throw ConfigError(
        fmt::format("rollout: the policy predicts {} actions, the executor needs T_p = {}",
                    policy_.horizon(), config_.executor.t_pred));
  }
}

RolloutEpisode Rollout::run(std::uint64_t seed, Rng& rng,
                            const std::function<void(double)>& on_step) {
  RolloutEpisode out;
  Executor executor(config_.executor, config_.limits);
  sim::Observation o = env_.reset(seed);
  sim::EpisodeBuilder builder(env_, seed);
  executor.reset(o.robot, o.time);
  std::deque<ObservationFrame> history;
  const std::vector<std::string> cameras = policy_.cameras();
  ChunkDecision current;  // of the chunk being executed
  ChunkDecision pending;
  int tick = 0;
  int chunk = -1;
  bool done = false;
  StateVector command = executor.last_command();
  using Clock = std::chrono::steady_clock;
  const auto seconds_since = [](Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
  };
  while (!done) {
    std::map<std::string, sim::Image> views;  // camera -> image, as the recorder names them
    const Clock::time_point render_start = Clock::now();
    for (const std::string& camera : cameras) views[camera] = env_.render(camera);
    out.simulator_wall_s += seconds_since(render_start);
    ObservationFrame frame{o.time, o.robot, sim::observation_features(env_, o), {}};
    for (const auto& [camera, image] : views) frame.images[camera + "_image"] = image;
    history.push_back(std::move(frame));
    const ObservationFrame& now = history.back();
    while (!history.empty() && history.front().time < o.time - config_.history_s - 1e-9)
      history.pop_front();
    if (tick % config_.ticks_per_action == 0) {
      if (executor.needs_chunk()) {
        const Clock::time_point policy_start = Clock::now();
        pending = policy_.decide(history, rng);
        out.policy_wall_s += seconds_since(policy_start);
        executor.submit(pending.chunk, policy_.mask(), o.robot,
                        o.time + config_.executor.latency_s);
        ++out.chunks;
      }
      const ExecutorStep step = executor.step(o.robot, o.time);
      if (step.aligned_start) current = pending;
      command = step.command;
      chunk = step.chunk;
      out.executed.push_back(command);
      out.executed_time.push_back(o.time);
    }
    builder.add_frame(o, now.features, command, chunk, views);
    builder.add_info("reward", Eigen::VectorXf::Constant(1, static_cast<float>(current.reward)));
    builder.add_info("active_basin",
                     Eigen::VectorXf::Constant(1, static_cast<float>(current.active_basin)));
    builder.add_info("pull_weight",
                     Eigen::VectorXf::Constant(1, static_cast<float>(current.pull_weight)));
    const Clock::time_point step_start = Clock::now();
    const sim::StepResult r = env_.step(command);
    out.simulator_wall_s += seconds_since(step_start);
    builder.add_events(r.events);
    ++tick;
    o = r.observation;
    done = r.done ||
           (config_.stop_after_steps > 0 && env_.stats().steps_done >= config_.stop_after_steps);
    if (on_step) on_step(o.time);
    for (const sim::Event& e : r.events) {
      if (e.kind == sim::EventKind::kReset) {
        // the scene (and the robot) were put back: start over from the restored state
        executor.reset(o.robot, o.time);
        history.clear();
        command = executor.last_command();
        tick = 0;
        ++out.resets;
        break;
      }
    }
  }
  out.record = builder.finish();
  out.stats = env_.stats();
  return out;
}

}  // namespace tandem
