#include "tandem/study/sim_robot.hpp"

#include <fmt/format.h>

#include <mutex>
#include <thread>

#include "tandem/core/error.hpp"
#include "tandem/sim/recorder.hpp"

namespace tandem {

namespace {

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

// One Env's renderer, shared by the SimRobot and the frames that render later: one at a time,
// since the offscreen context and the Env's scratch pose are one.
struct SimRobot::Rendering {
  explicit Rendering(sim::Env& e) : env(e) {}
  Image render(const std::string& camera, const sim::PoseSnapshot* at) {
    std::lock_guard lock(mutex);
    const auto start = std::chrono::steady_clock::now();
    Image image = at ? env.render(camera, *at) : env.render(camera);
    wall_s += seconds_since(start);
    ++images;
    return image;
  }
  sim::Env& env;
  std::mutex mutex;
  double wall_s = 0.0;
  long images = 0;
};

// A frame's cameras, rendered from the poses of its tick when first read.
class SimRobot::SnapshotImages final : public DeferredImages {
 public:
  SnapshotImages(std::shared_ptr<Rendering> rendering, sim::PoseSnapshot pose,
                 std::vector<std::string> cameras)
      : rendering_(std::move(rendering)), pose_(std::move(pose)), cameras_(std::move(cameras)) {}

  [[nodiscard]] const Image* get(const std::string& key) const override {
    std::lock_guard lock(mutex_);
    if (const auto it = rendered_.find(key); it != rendered_.end()) return &it->second;
    for (const std::string& camera : cameras_) {
      if (camera + "_image" == key)
        return &rendered_.emplace(key, rendering_->render(camera, &pose_)).first->second;
    }
    return nullptr;
  }

 private:
  std::shared_ptr<Rendering> rendering_;
  sim::PoseSnapshot pose_;
  std::vector<std::string> cameras_;
  mutable std::mutex mutex_;
  mutable std::map<std::string, Image> rendered_;
};

sim::EnvOptions with_camera_size(sim::EnvOptions options, const std::vector<Camera>& cameras) {
  for (const Camera& c : cameras) {
    if (c.height != cameras.front().height || c.width != cameras.front().width) {
      throw ConfigError(fmt::format(
          "the policy reads camera \"{}\" at {} x {} and \"{}\" at {} x {}; the simulator "
          "renders every camera at one size",
          cameras.front().name, cameras.front().height, cameras.front().width, c.name, c.height,
          c.width));
    }
  }
  if (!cameras.empty()) {
    options.image_height = cameras.front().height;
    options.image_width = cameras.front().width;
  }
  return options;
}

SimRobot::SimRobot(sim::Env& env, SimRobotOptions options)
    : env_(env), options_(options), rendering_(std::make_shared<Rendering>(env)) {}

void SimRobot::set_cameras(const std::vector<Camera>& cameras) {
  const sim::EnvOptions& o = env_.options();
  cameras_.clear();
  for (const Camera& c : cameras) {
    if (c.name != "scene" && c.name != "wrist") {
      throw ConfigError(fmt::format(
          "the policy reads camera \"{}\", the simulator has \"scene\" and \"wrist\"", c.name));
    }
    if (c.height != o.image_height || c.width != o.image_width) {
      throw ConfigError(fmt::format(
          "the policy reads camera \"{}\" at {} x {} (height x width), the simulator renders "
          "{} x {}: build its EnvOptions with with_camera_size()",
          c.name, c.height, c.width, o.image_height, o.image_width));
    }
    cameras_.push_back(c.name);
  }
}

void SimRobot::start(std::uint64_t seed, const sim::ResetOptions& reset) {
  observation_ = env_.reset(seed, reset);
  target_ = observation_.robot.vector();
  steps_ = 0;
  frame_.reset();
  stop_reason_.reset();
  started_ = std::chrono::steady_clock::now();
}

ObservationFrame SimRobot::observe() {
  if (!frame_) {
    ObservationFrame f;
    f.time = options_.real_time ? observation_.time : now();
    f.robot = observation_.robot;
    f.features = sim::observation_features(env_, observation_);
    if (!cameras_.empty()) {
      if (options_.defer_rendering && !options_.real_time) {
        f.deferred_images =
            std::make_shared<SnapshotImages>(rendering_, env_.pose_snapshot(), cameras_);
      } else {
        for (const std::string& camera : cameras_)
          f.images[camera + "_image"] = rendering_->render(camera, nullptr);
      }
    }
    for (const EePose& hand : observation_.hands) f.hands.push_back(hand.position);
    frame_ = std::move(f);
  }
  return *frame_;
}

std::map<std::string, Image> SimRobot::views() {
  if (!frame_) (void)observe();
  const ObservationFrame& f = *frame_;
  std::map<std::string, Image> views;
  for (const std::string& camera : cameras_) views[camera] = *f.image(camera + "_image");
  return views;
}

double SimRobot::simulator_wall_s() const {
  std::lock_guard lock(rendering_->mutex);  // a frame may be rendering on the inference thread
  return simulator_wall_s_ + rendering_->wall_s;
}

long SimRobot::images_rendered() const {
  std::lock_guard lock(rendering_->mutex);
  return rendering_->images;
}

double SimRobot::now() {
  // simulated time counts whole steps of the nominal period: the physics advances in multiples
  // of its timestep, which can differ from 1 / control_hz by a few percent, and a clock that
  // drifted from the controller's ticks would turn every tick late
  return options_.real_time ? seconds_since(started_)
                            : static_cast<double>(steps_) * env_.control_period();
}

RobotStatus SimRobot::step_once() {
  const auto start = std::chrono::steady_clock::now();
  const sim::StepResult r = env_.step(target_);
  simulator_wall_s_ += seconds_since(start);
  observation_ = r.observation;
  ++steps_;
  frame_.reset();
  if (observer_) observer_(r);
  if (r.done || stop_reason_ ||
      (options_.stop_after_steps > 0 && env_.stats().steps_done >= options_.stop_after_steps)) {
    return RobotStatus::kFinished;
  }
  for (const sim::Event& e : r.events) {
    if (e.kind == sim::EventKind::kReset) return RobotStatus::kRestarted;
  }
  return RobotStatus::kRunning;
}

RobotStatus SimRobot::wait_until(double time) {
  // half a step of slack: the deadlines and the step counter add their periods in other orders
  const double slack = 0.5 * env_.control_period();
  if (options_.real_time) {
    std::this_thread::sleep_until(started_ +
                                  std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                      std::chrono::duration<double>(time)));
  }
  // in real time the physics catches up with the wall clock, whatever the ticks did meanwhile
  const double until = options_.real_time ? now() : time;
  const auto physics_now = [&] { return options_.real_time ? observation_.time : now(); };
  RobotStatus status = RobotStatus::kRunning;
  while (status == RobotStatus::kRunning && physics_now() < until - slack) status = step_once();
  return status;
}

void SimRobot::emergency_stop(const std::string& reason) noexcept {
  try {
    target_ = observation_.robot.vector();  // brake where the arm is
    stop_reason_ = reason;
  } catch (...) {
    // a string copy failed: the target is already the measured pose
  }
}

}  // namespace tandem
