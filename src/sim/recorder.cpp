#include "tandem/sim/recorder.hpp"

#include <memory>
#include <nlohmann/json.hpp>

#include "tandem/sim/execution_noise.hpp"
#include "tandem/sim/renderer.hpp"
#include "tandem/sim/teleoperator.hpp"

namespace tandem::sim {

std::map<std::string, int> collaborator_phase_codes() {
  std::map<std::string, int> codes;
  for (int p = 0; p <= static_cast<int>(CollaboratorPhase::kAwaitRobot); ++p) {
    codes[to_string(static_cast<CollaboratorPhase>(p))] = p;
  }
  return codes;
}

std::map<std::string, int> teleoperator_phase_codes() {
  std::map<std::string, int> codes;
  for (int p = 0; p <= static_cast<int>(TeleopPhase::kPlace); ++p) {
    codes[to_string(static_cast<TeleopPhase>(p))] = p;
  }
  return codes;
}

std::string env_config_json(const EnvOptions& o) {
  const nlohmann::json j = {
      {"task", o.task},
      {"idle", o.idle},
      {"control_hz", o.control_hz},
      {"time_limit", o.time_limit},
      {"image_width", o.image_width},
      {"image_height", o.image_height},
      {"arm", {{"max_speed", o.arm.max_speed}, {"max_accel", o.arm.max_accel}}}};
  return j.dump();
}

DatasetInfo dataset_info(const EnvOptions& options) {
  DatasetInfo info;
  info.task = options.task;
  info.fps = options.control_hz;
  info.env_config_json = env_config_json(options);
  info.phase_codes = collaborator_phase_codes();
  return info;
}

namespace {

Eigen::VectorXf pose_position(const EePose& p) { return p.position.cast<float>(); }
Eigen::VectorXf pose_quaternion(const EePose& p) {
  return Eigen::Vector4f(
      static_cast<float>(p.orientation.x()), static_cast<float>(p.orientation.y()),
      static_cast<float>(p.orientation.z()), static_cast<float>(p.orientation.w()));
}

}  // namespace

std::map<std::string, Eigen::VectorXf> observation_features(const Env& env, const Observation& o) {
  std::map<std::string, Eigen::VectorXf> f;
  f["eef_pos"] = o.robot.pose.position.cast<float>();
  f["eef_quat"] = pose_quaternion(o.robot.pose);
  f["gripper"] = Eigen::VectorXf::Constant(1, static_cast<float>(o.robot.gripper));
  f["hand_left_pos"] = pose_position(o.hands[0]);
  f["hand_left_quat"] = pose_quaternion(o.hands[0]);
  f["hand_right_pos"] = pose_position(o.hands[1]);
  f["hand_right_quat"] = pose_quaternion(o.hands[1]);
  const auto& objects = env.scene().spec().objects;
  for (std::size_t i = 0; i < objects.size(); ++i) {
    f[objects[i].name + "_pos"] = pose_position(o.objects[i]);
    f[objects[i].name + "_quat"] = pose_quaternion(o.objects[i]);
  }
  return f;
}

EpisodeBuilder::EpisodeBuilder(const Env& env, std::uint64_t seed) : env_(env) {
  record_.task = env.options().task;
  record_.profile = env.options().profile.name;
  record_.seed = seed;
}

void EpisodeBuilder::add_frame(const Observation& o,
                               const std::map<std::string, Eigen::VectorXf>& features,
                               const StateVector& action, int robot_phase,
                               const std::map<std::string, Image>& images) {
  record_.timestamps.push_back(o.time);
  for (const auto& [key, value] : features) rows_[key].push_back(value);
  for (const auto& [camera, image] : images) {
    ImageSeries& series = record_.images[camera + "_image"];
    series.height = image.height;
    series.width = image.width;
    series.pixels.insert(series.pixels.end(), image.pixels.begin(), image.pixels.end());
  }
  actions_.push_back(action.cast<float>());
  record_.phase.push_back(static_cast<std::int32_t>(env_.ground_truth().phase));
  record_.robot_phase.push_back(robot_phase);
}

void EpisodeBuilder::add_info(const std::string& key, const Eigen::VectorXf& value) {
  info_[key].push_back(value);
}

void EpisodeBuilder::add_events(const std::vector<Event>& events) {
  for (const Event& ev : events) {
    events_.push_back({{"t", ev.time},
                       {"kind", to_string(ev.kind)},
                       {"severity", to_string(ev.severity)},
                       {"object", ev.object},
                       {"detail", ev.detail}});
  }
}

namespace {

// rows are collected in vectors and packed once: conservativeResize per frame would be O(N^2)
FrameMatrix pack(const std::vector<Eigen::VectorXf>& list) {
  FrameMatrix m(static_cast<Eigen::Index>(list.size()), list.empty() ? 0 : list.front().size());
  for (std::size_t i = 0; i < list.size(); ++i)
    m.row(static_cast<Eigen::Index>(i)) = list[i].transpose();
  return m;
}

}  // namespace

EpisodeRecord EpisodeBuilder::finish() {
  for (const auto& [key, list] : rows_) record_.obs[key] = pack(list);
  for (const auto& [key, list] : info_) record_.info[key] = pack(list);
  record_.actions = pack(actions_);
  if (record_.actions.rows() == 0) record_.actions.resize(0, kStateDim);
  record_.events_json = events_.dump();
  record_.success = env_.stats().success;
  record_.progress = env_.stats().progress;
  const Collaborator& person = env_.collaborator();
  nlohmann::json collaborator = nlohmann::json::parse(profile_json(person.profile()));
  collaborator["episode"] = {
      {"hand_height", person.hand_height()}, {"reach", person.reach()}, {"speed", person.speed()}};
  record_.collaborator_json = collaborator.dump();
  return std::move(record_);
}

EpisodeRecord record_episode(Env& env, std::uint64_t seed, const Driver& driver, Renderer* renderer,
                             const std::vector<std::string>& cameras, const ResetOptions& reset,
                             ExecutionNoise* execution) {
  Observation o = env.reset(seed, reset);
  EpisodeBuilder builder(env, seed);
  bool done = false;
  std::vector<Event> last_events;  // of the step that led to `o`
  while (!done) {
    int phase = -1;
    const StateVector action = driver(o, phase);
    std::map<std::string, Image> images;
    if (renderer) {
      for (const std::string& camera : cameras) images[camera] = renderer->render(env, camera);
    }
    builder.add_frame(o, observation_features(env, o), action, phase, images);
    StateVector executed = action;
    if (execution) {
      executed = execution->perturb(action, o, last_events);
      builder.add_info("executed_action", executed.cast<float>());
    }
    const StepResult r = env.step(executed);
    builder.add_events(r.events);
    last_events = r.events;
    o = r.observation;
    done = r.done;
  }
  return builder.finish();
}

Driver teleoperator_driver(Env& env, std::uint64_t seed, const TeleoperatorConfig& config) {
  std::shared_ptr<Teleoperator> teleop = make_teleoperator(env.options().task, config);
  auto started = std::make_shared<bool>(false);
  return [teleop, started, &env, seed](const Observation& o, int& phase) {
    if (!*started) {
      teleop->reset(seed, o, env);
      *started = true;
    }
    const StateVector a = teleop->act(o);
    phase = static_cast<int>(teleop->phase());
    return a;
  };
}

}  // namespace tandem::sim
