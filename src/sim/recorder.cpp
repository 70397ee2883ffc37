#include "tandem/sim/recorder.hpp"

#include <memory>
#include <nlohmann/json.hpp>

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

namespace {

Eigen::VectorXf pose_position(const EePose& p) { return p.position.cast<float>(); }
Eigen::VectorXf pose_quaternion(const EePose& p) {
  return Eigen::Vector4f(
      static_cast<float>(p.orientation.x()), static_cast<float>(p.orientation.y()),
      static_cast<float>(p.orientation.z()), static_cast<float>(p.orientation.w()));
}

}  // namespace

EpisodeRecord record_episode(Env& env, std::uint64_t seed, const Driver& driver, Renderer* renderer,
                             const std::vector<std::string>& cameras) {
  EpisodeRecord e;
  e.task = env.options().task;
  e.profile = env.options().profile.name;
  e.seed = seed;
  Observation o = env.reset(seed);
  nlohmann::json events = nlohmann::json::array();
  const auto& objects = env.scene().spec().objects;
  // rows are collected in vectors and packed once: conservativeResize per frame would be O(N^2)
  std::map<std::string, std::vector<Eigen::VectorXf>> rows;
  std::vector<Eigen::VectorXf> actions;
  bool done = false;
  while (!done) {
    int phase = -1;
    const StateVector action = driver(o, phase);
    e.timestamps.push_back(o.time);
    rows["eef_pos"].push_back(o.robot.pose.position.cast<float>());
    rows["eef_quat"].push_back(pose_quaternion(o.robot.pose));
    rows["gripper"].push_back(Eigen::VectorXf::Constant(1, static_cast<float>(o.robot.gripper)));
    rows["hand_left_pos"].push_back(pose_position(o.hands[0]));
    rows["hand_left_quat"].push_back(pose_quaternion(o.hands[0]));
    rows["hand_right_pos"].push_back(pose_position(o.hands[1]));
    rows["hand_right_quat"].push_back(pose_quaternion(o.hands[1]));
    for (std::size_t i = 0; i < objects.size(); ++i) {
      rows[objects[i].name + "_pos"].push_back(pose_position(o.objects[i]));
      rows[objects[i].name + "_quat"].push_back(pose_quaternion(o.objects[i]));
    }
    if (renderer) {
      for (const std::string& camera : cameras) {
        ImageSeries& series = e.images[camera + "_image"];
        const Image image = renderer->render(env, camera);
        series.height = image.height;
        series.width = image.width;
        series.pixels.insert(series.pixels.end(), image.pixels.begin(), image.pixels.end());
      }
    }
    actions.push_back(action.cast<float>());
    e.phase.push_back(static_cast<std::int32_t>(env.ground_truth().phase));
    e.robot_phase.push_back(phase);
    const StepResult r = env.step(action);
    for (const Event& ev : r.events) {
      events.push_back({{"t", ev.time},
                        {"kind", to_string(ev.kind)},
                        {"severity", to_string(ev.severity)},
                        {"object", ev.object},
                        {"detail", ev.detail}});
    }
    o = r.observation;
    done = r.done;
  }
  for (auto& [key, list] : rows) {
    FrameMatrix& m = e.obs[key];
    m.resize(static_cast<Eigen::Index>(list.size()), list.front().size());
    for (std::size_t i = 0; i < list.size(); ++i)
      m.row(static_cast<Eigen::Index>(i)) = list[i].transpose();
  }
  e.actions.resize(static_cast<Eigen::Index>(actions.size()), kStateDim);
  for (std::size_t i = 0; i < actions.size(); ++i)
    e.actions.row(static_cast<Eigen::Index>(i)) = actions[i].transpose();
  e.events_json = events.dump();
  e.success = env.stats().success;
  e.progress = env.stats().progress;
  return e;
}

Driver teleoperator_driver(Env& env, std::uint64_t seed) {
  std::shared_ptr<Teleoperator> teleop = make_teleoperator(env.options().task);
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
