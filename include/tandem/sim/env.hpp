#pragma once
// The collaborative assembly simulator with a gym-like API: reset(seed) -> observation,
// step(action) -> observation + labelled events.

#include <mujoco/mujoco.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tandem/core/robot_state.hpp"
#include "tandem/sim/cartesian_tracker.hpp"
#include "tandem/sim/collaborator.hpp"
#include "tandem/sim/events.hpp"
#include "tandem/sim/profile.hpp"
#include "tandem/sim/renderer.hpp"
#include "tandem/sim/scene.hpp"
#include "tandem/sim/task.hpp"

namespace tandem::sim {

/// Simulator settings.
struct EnvOptions {
  std::string task = "mini-chair";
  CollaboratorProfile profile = training_profiles().front();
  bool idle = false;         ///< idle trial: robot holds an item at the waiting pose, person idle
  double control_hz = 20.0;  ///< rate of step()
  double time_limit = 0.0;   ///< s; 0 = the task's (Mini-Chair 6, Abstract Assembly 3, idle 5 min)
  int image_width = 96;      ///< camera resolution for render()
  int image_height = 96;
  CartesianLimits arm;  ///< the simulated arm's Cartesian controller

  /// Throws ConfigError naming the field (an unknown task lists the known ones).
  void validate() const;
};

/// Per-episode overrides for Env::reset (gym's `options`); unset fields keep the Env's.
struct ResetOptions {
  std::optional<CollaboratorProfile> profile;  ///< the person for this and later episodes
  std::optional<bool> idle;                    ///< idle trial or task episode
};

/// What the robot can observe.
struct Observation {
  double time = 0.0;
  RobotState robot;             ///< tool centre point pose and measured gripper opening
  EePose hands[2];              ///< the person's left and right hand
  std::vector<EePose> objects;  ///< every task object, in scene order
};

/// The latent truth behind an observation (recorded, never shown to a policy).
struct GroundTruth {
  CollaboratorPhase phase = CollaboratorPhase::kRest;
  HandSignal signal[2] = {HandSignal::kNone, HandSignal::kNone};
  int next_step = 0;       ///< index of the task step to do next (steps count when done)
  int robot_holding = -1;  ///< object in the gripper, or -1
  int hand_holding[2] = {-1, -1};
  std::string intent;  ///< the latent intent, in words
};

/// Per-episode figures (SPEC §8).
struct EpisodeStats {
  int steps_done = 0;
  int steps_total = 0;
  double progress = 0.0;      ///< steps_done / steps_total (1 for an idle trial)
  double duration = 0.0;      ///< simulated seconds
  double human_wait = 0.0;    ///< s the person had a hand out waiting for the robot
  double robot_active = 0.0;  ///< s the tool centre point moved faster than 1 cm/s
  double path_length = 0.0;   ///< m travelled by the tool centre point
  int mistakes = 0;
  int failures = 0;
  int handover_mistakes = 0;  ///< of the mistakes, those in a hand-over (the rest: manipulation)
  int handover_failures = 0;  ///< of the failures, those in a hand-over
  int false_starts = 0;
  int false_commitments = 0;
  int wrong_commitments = 0;
  int handover_collisions = 0;
  bool success = false;  ///< every step done within the time limit
};

/// What the cameras see at one instant: joint positions, mocap poses and the camera and light
/// poses of the last step (the model is the same in every episode). Env::pose_snapshot() takes
/// one per tick for a few hundred bytes; Env::render(camera, snapshot) renders it later.
struct PoseSnapshot {
  std::vector<double> qpos;
  std::vector<double> mocap_pos;
  std::vector<double> mocap_quat;
  std::vector<double> cam_xpos;
  std::vector<double> cam_xmat;
  std::vector<double> light_xpos;
  std::vector<double> light_xdir;
};

/// One step's outcome.
struct StepResult {
  Observation observation;
  std::vector<Event> events;
  bool done = false;  ///< task finished or time limit reached
};

/// The simulator. The model is compiled once in the constructor; each reset() starts a new
/// episode on the same model.
class Env {
 public:
  /// Throws ConfigError for invalid options.
  explicit Env(const EnvOptions& options);
  ~Env();
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;

  /// Starts an episode: latent intent and the person's timing are drawn from `seed`; `options`
  /// may change the person or the kind of episode (throws ConfigError for an idle trial of a task
  /// that has none).
  Observation reset(std::uint64_t seed, const ResetOptions& options = {});
  /// Applies one absolute target [x y z qx qy qz qw g] for 1 / control_hz seconds. The gripper
  /// keeps pointing down (the orientation entries are recorded, not applied); a non-finite target
  /// holds the previous one.
  StepResult step(const StateVector& action);

  /// The current observation.
  [[nodiscard]] Observation observe() const;
  /// The named camera's view ("scene" or "wrist") at the configured image size; the offscreen
  /// context is created on first use. Throws ConfigError for an unknown camera.
  [[nodiscard]] Image render(const std::string& camera);
  /// The named camera's view at `snapshot` (of this Env, any episode): the same pixels render()
  /// gave at that instant. Throws ConfigError for an unknown camera or a snapshot of another
  /// model.
  [[nodiscard]] Image render(const std::string& camera, const PoseSnapshot& snapshot);
  /// The poses render() would draw now.
  [[nodiscard]] PoseSnapshot pose_snapshot() const;
  /// The latent truth now.
  [[nodiscard]] GroundTruth ground_truth() const;
  /// Figures of the episode so far.
  [[nodiscard]] const EpisodeStats& stats() const { return stats_; }
  /// The task's steps for this episode's intent.
  [[nodiscard]] const std::vector<TaskStep>& task_steps() const { return steps_; }
  /// The task definition.
  [[nodiscard]] const Task& task() const { return *task_; }
  /// The scene (model side).
  [[nodiscard]] const Scene& scene() const { return scene_; }
  /// The physics state, for rendering.
  [[nodiscard]] mjData* data() const { return data_; }
  /// The options in force.
  [[nodiscard]] const EnvOptions& options() const { return options_; }
  /// The collaborator (for its drawn timing and profile).
  [[nodiscard]] const Collaborator& collaborator() const { return *collaborator_; }
  /// Seconds per step().
  [[nodiscard]] double control_period() const { return 1.0 / options_.control_hz; }
  /// The episode's time limit in seconds.
  [[nodiscard]] double time_limit() const;

 private:
  struct Release {
    double time = 0.0;
    bool by_robot = false;
    double still_since = -1.0;
  };

  void place_gripper(const Eigen::Vector3d& tcp, double opening);
  void place_hands();  // the hands' mocap bodies to the collaborator's hands_
  void attach_to_robot(int object);
  void follow_attachments();
  void scan_contacts(std::vector<Event>& events);
  void release_from_robot(std::vector<Event>& events);
  void settle_free_objects(std::vector<Event>& events);
  void reset_object(int object);
  void reset_to_waiting();
  void update_steps(std::vector<Event>& events);
  void complete_step(std::vector<Event>& events, int object, const char* how);
  void label_false_start(std::vector<Event>& events);
  void add(std::vector<Event>& events, EventKind kind, Severity severity, int object,
           std::string detail);
  [[nodiscard]] Eigen::Vector3d tcp() const;
  [[nodiscard]] std::string object_name(int object) const;

  EnvOptions options_;
  std::unique_ptr<Task> task_;
  Scene scene_;
  mjData* data_ = nullptr;
  int substeps_ = 1;
  CartesianTracker tracker_;
  std::unique_ptr<Collaborator> collaborator_;
  std::unique_ptr<Renderer> renderer_;
  mjData* snapshot_data_ = nullptr;  ///< where render(camera, snapshot) poses the scene
  HandsState hands_;
  std::string intent_;
  std::vector<TaskStep> steps_;
  std::size_t next_step_ = 0;

  double time_ = 0.0;
  Eigen::Vector3d target_ = Eigen::Vector3d::Zero();
  double gripper_command_ = 1.0;
  int robot_holding_ = -1;
  Eigen::Vector3d robot_rel_pos_ = Eigen::Vector3d::Zero();
  Eigen::Quaterniond robot_rel_quat_ = Eigen::Quaterniond::Identity();
  double grip_q_[2] = {0.0, 0.0};             // finger positions when the held item was grasped
  std::vector<std::optional<Release>> free_;  // per object: released and not yet settled
  bool closing_ = false;                      // the gripper is commanded closed
  bool grasped_while_closed_ = false;
  bool object_near_at_close_ = false;
  bool hand_contact_[2] = {false, false};
  bool false_start_armed_ = false;
  double last_progress_time_ = 0.0;
  bool stuck_reported_ = false;
  double reset_due_ = -1.0;  // idle trial: time at which the waiting state is restored
  Eigen::Vector3d last_tcp_ = Eigen::Vector3d::Zero();
  HandSignal last_signal_[2] = {HandSignal::kNone, HandSignal::kNone};
  EpisodeStats stats_;
};

}  // namespace tandem::sim
