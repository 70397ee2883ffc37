#pragma once
// A collaborative task: its scene, its steps and the person's script, drawn per episode from the
// latent intent (paper Sec. 4).

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "tandem/core/random.hpp"
#include "tandem/sim/collaborator.hpp"
#include "tandem/sim/scene.hpp"

namespace tandem::sim {

/// Where the robot waits and where hands meet (metres, table top at z = 0).
struct TaskLayout {
  Eigen::Vector3d robot_home{0.0, -0.15, 0.25};  ///< the robot's home pose (tool centre point)
  Eigen::Vector3d wait_pose{0.0, -0.04, 0.20};   ///< pre-hand-over pose, holding the item
  Eigen::Vector3d zone{0.0, 0.10, 0.15};         ///< centre of the hand-over zone
  Eigen::Vector3d hand_rest[2] = {{-0.18, 0.42, 0.03}, {0.18, 0.42, 0.03}};
};

/// One thing the robot must get done, in order.
struct TaskStep {
  enum class Kind {
    kDeliver,   ///< put the item into the person's hand
    kTakeBack,  ///< take the item the person hands back and put it back in its tray
    kPlace,     ///< put the item down at `place`
  };
  Kind kind = Kind::kDeliver;
  std::vector<int> objects;  ///< the items that do it (several when any of them is right)
  int hand = 1;              ///< kDeliver / kTakeBack: the person's hand (0 left, 1 right)
  Eigen::Vector2d place = Eigen::Vector2d::Zero();  ///< kPlace: where the item must rest

  /// True when `object` is one of the items that do this step.
  [[nodiscard]] bool accepts(int object) const;
};

/// What one episode asks for, given the latent intent drawn for it.
struct EpisodePlan {
  std::vector<TaskStep> steps;
  std::vector<ScriptStep> script;
  std::string intent;  ///< the latent intent, in words (e.g. "seat first", "red purple blue red")
};

/// A task definition; one object serves every episode.
class Task {
 public:
  virtual ~Task() = default;
  /// The task's name, e.g. "mini-chair".
  [[nodiscard]] virtual std::string name() const = 0;
  /// Time limit of an episode (s).
  [[nodiscard]] virtual double time_limit() const = 0;
  /// The scene.
  [[nodiscard]] virtual SceneSpec scene(int image_width, int image_height) const = 0;
  /// Poses of the robot and the person (the TaskLayout defaults unless a task moves them).
  [[nodiscard]] virtual const TaskLayout& layout() const;
  /// Draws an episode's latent intent and returns its steps and script.
  [[nodiscard]] virtual EpisodePlan plan(Rng& rng) const = 0;
  /// The item the robot holds at the waiting pose in an idle trial, or -1 when the task has none.
  [[nodiscard]] virtual int idle_item() const { return -1; }
  /// The person's script in an idle trial: what they do while the robot waits with idle_item()
  /// and no signal ever comes (by default hands on the table, for good).
  [[nodiscard]] virtual std::vector<ScriptStep> idle_script() const { return {ScriptStep{}}; }
};

/// The task called `name`; throws ConfigError listing the known tasks otherwise.
[[nodiscard]] std::unique_ptr<Task> make_task(const std::string& name);

/// Every task name tandem knows.
[[nodiscard]] const std::vector<std::string>& task_names();

}  // namespace tandem::sim
