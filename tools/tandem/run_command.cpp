#include <fmt/format.h>

#include <algorithm>
#include <optional>

#include "commands.hpp"
#include "policy_source.hpp"
#include "progress.hpp"
#include "safety_options.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/runtime/controller.hpp"
#include "tandem/runtime/transition.hpp"
#include "tandem/sim/recorder.hpp"
#include "tandem/study/sim_robot.hpp"

namespace tandem::cli {

namespace {

struct RunOptions {
  std::string robot = "sim";
  PolicySource source;
  std::string task = "mini-chair";
  std::string profile = "held-out-1";
  bool idle = false;
  int t_exec = 8;
  double speed = 1.0;
  double duration_s = 60.0;
  double max_observation_age_ms = 250.0;
  double max_reply_age_ms = 1000.0;
  SafetyOptions safety;
  std::uint64_t seed = 1000;
  std::string out;
  bool overwrite = false;
  bool record_images = false;
};

// "median / p99" of a series in milliseconds
std::string ms_summary(const std::vector<double>& seconds) {
  if (seconds.empty()) return "none";
  return fmt::format("median {:.2f} ms, p99 {:.2f} ms, max {:.2f} ms", 1e3 * median(seconds),
                     1e3 * percentile(seconds, 99.0),
                     1e3 * *std::max_element(seconds.begin(), seconds.end()));
}

void run(const RunOptions& o) {
  if (o.robot != "sim") {
    throw ConfigError(
        fmt::format("--robot {}: only \"sim\" is built in; a real arm implements tandem::Robot "
                    "(docs/robot.md)",
                    o.robot));
  }
  if (!(o.duration_s > 0.0))
    throw ConfigError(fmt::format("--duration must be positive seconds, got {}", o.duration_s));
  double policy_rate_hz = 10.0;
  const std::unique_ptr<ChunkPolicy> policy = make_policy(o.source, policy_rate_hz);

  ControllerConfig config;
  config.executor.t_pred = policy->horizon();
  config.executor.t_exec = o.t_exec;
  config.executor.speed = o.speed;
  config.executor.policy_rate_hz = policy_rate_hz;
  config.executor.mode = InferenceMode::kAsync;  // asks ahead by the measured latency
  transition_strategy(o.source.transition).apply(config.executor);
  config.limits = o.safety.apply();
  config.inference = InferenceThread::kWorker;
  config.observations_per_command = 2;  // the simulator records at twice the command rate
  config.max_observation_age_s = o.max_observation_age_ms / 1000.0;
  config.max_reply_age_s = o.max_reply_age_ms / 1000.0;
  config.validate();

  sim::EnvOptions env_options = with_camera_size({}, policy->cameras());
  env_options.task = o.task;
  env_options.profile = sim::profile_by_name(o.profile);
  env_options.idle = o.idle;
  env_options.control_hz = 1.0 / config.tick_period();
  sim::Env env(env_options);
  SimRobot robot(env, {.real_time = true});

  std::optional<DatasetWriter> writer;
  if (!o.out.empty()) writer.emplace(o.out, sim::dataset_info(env.options()), o.overwrite);
  fmt::print("tandem run --robot sim: {} on {} with {}, T_a {}, speed {}, {} s in real time\n",
             o.source.remote.empty() ? o.source.policy : o.source.remote, o.task, o.profile,
             o.t_exec, o.speed, o.duration_s);
  fmt::print("safety: {}\n", describe(config.limits, config.executor.control_period()));

  Rng rng(o.seed);
  robot.start(o.seed);
  sim::EpisodeBuilder builder(env, o.seed);
  robot.on_step([&](const sim::StepResult& r) { builder.add_events(r.events); });
  Controller controller(config, *policy, robot, rng);
  controller.reset();
  Progress progress("run", static_cast<int>(o.duration_s));
  std::vector<SafetyEvent> last_events;
  controller.run([&](const ControlTick& t) {
    builder.add_frame(robot.observation(), t.frame.features, t.command, t.chunk,
                      o.record_images ? robot.views() : std::map<std::string, Image>{});
    builder.add_info("reward", Eigen::VectorXf::Constant(1, static_cast<float>(t.decision.reward)));
    for (const SafetyEvent& e : t.events) {
      if (e.kind == SafetyEventKind::kHold || e.kind == SafetyEventKind::kNonFiniteObservation)
        fmt::print(stderr, "\n{:.3f} s: {}: {}\n", t.time, to_string(e.kind), e.detail);
    }
    progress.update(static_cast<int>(t.time),
                    fmt::format("{} chunks, task {}/{}", controller.stats().chunks,
                                env.stats().steps_done, env.stats().steps_total));
    return t.time < o.duration_s;
  });
  progress.finish();
  if (writer) {
    writer->append(builder.finish());
    writer->close(0);
  }

  const ControllerStats& s = controller.stats();
  const double wall = robot.now();
  const sim::EpisodeStats& task = env.stats();
  fmt::print("control loop: {} ticks in {:.1f} s ({:.1f} Hz, target {:.1f} Hz), {} commands\n",
             s.ticks, wall, s.ticks / wall, 1.0 / config.tick_period(), s.commands);
  fmt::print("tick lateness: {}; deadline misses {} ({:.1f} per minute)\n",
             ms_summary(s.lateness_s), s.deadline_misses, 60.0 * s.deadline_misses / wall);
  fmt::print("inference: {} chunks; request to usable {}; inside the policy {}\n", s.chunks,
             ms_summary(s.inference_latency_s), ms_summary(s.policy_compute_s));
  std::string events;
  for (const auto& [kind, n] : s.events) events += fmt::format(" {} {}", to_string(kind), n);
  fmt::print("safety events:{}\n", events.empty() ? " none" : events);
  fmt::print(
      "task: {}/{} steps (progress {:.2f}), {} mistakes, {} failures, {} hand-over collisions, "
      "{} false starts, {} false commitments{}\n",
      task.steps_done, task.steps_total, task.progress, task.mistakes, task.failures,
      task.handover_collisions, task.false_starts, task.false_commitments,
      o.out.empty() ? "" : "; log -> " + o.out);
}

}  // namespace

void add_run_command(CLI::App& app) {
  auto o = std::make_shared<RunOptions>();
  CLI::App* cmd = app.add_subcommand(
      "run",
      "The controller in real time on a robot: inference on its own thread, the executor "
      "at the control rate, safety limits in SI units");
  cmd->add_option("--robot", o->robot, "which robot (\"sim\": the simulator in real time)")
      ->capture_default_str();
  add_policy_source_options(*cmd, o->source);
  cmd->add_option("--task", o->task, "simulator task")->capture_default_str();
  cmd->add_option("--profile", o->profile, "simulated collaborator")->capture_default_str();
  cmd->add_flag("--idle", o->idle, "an idle trial (the person never asks)");
  cmd->add_option("--t-exec", o->t_exec, "T_a: actions executed per chunk")->capture_default_str();
  cmd->add_option("--speed", o->speed, "execution rate / training rate")->capture_default_str();
  cmd->add_option("--duration", o->duration_s, "seconds to run (the task may end earlier)")
      ->capture_default_str();
  cmd->add_option("--max-observation-age-ms", o->max_observation_age_ms,
                  "older measurements are not acted on: the robot holds")
      ->capture_default_str();
  cmd->add_option("--max-reply-age-ms", o->max_reply_age_ms,
                  "a policy reply later than this after its request is dropped and asked for "
                  "again; the third in a row stops the run")
      ->capture_default_str();
  add_safety_options(*cmd, o->safety);
  cmd->add_option("--seed", o->seed, "simulator and sampling seed")->capture_default_str();
  cmd->add_option("--out", o->out, "log in the dataset layout (.h5)");
  cmd->add_flag("--overwrite", o->overwrite, "replace an existing --out file");
  cmd->add_flag("--record-images", o->record_images,
                "keep the policy's camera images in --out (0.85 MB per second for two 84 px "
                "cameras at speed 1)");
  cmd->callback([o] { run(*o); });
}

}  // namespace tandem::cli
