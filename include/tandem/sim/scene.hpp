#pragma once
// The MuJoCo scene: MJCF written by tandem, compiled once per task (the immutable model half of
// MuJoCo's model/data split).

#include <mujoco/mujoco.h>

#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

namespace tandem::sim {

/// A free object on the table (a box).
struct ObjectSpec {
  std::string name;
  Eigen::Vector3d half_size{0.01, 0.01, 0.01};  ///< box half extents (m)
  Eigen::Vector4d rgba{0.5, 0.5, 0.5, 1.0};
  double mass = 0.1;               ///< kg
  Eigen::Vector2d home{0.0, 0.0};  ///< x, y of its tray spot; it rests on the table
};

/// A fixed landmark on the table (a box that does not move: trays, the chair base, slots).
struct FixtureSpec {
  std::string name;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< centre (m)
  Eigen::Vector3d half_size{0.02, 0.02, 0.005};
  Eigen::Vector4d rgba{0.6, 0.6, 0.6, 1.0};
};

/// The largest view a Renderer draws (the offscreen buffer; the camera images' size if larger).
inline constexpr int kMaxViewWidth = 640;
inline constexpr int kMaxViewHeight = 480;

/// What goes into a scene besides the robot, the table and the two hands.
struct SceneSpec {
  std::vector<ObjectSpec> objects;
  std::vector<FixtureSpec> fixtures;
  int image_width = 96;  ///< the cameras' image size (pixels)
  int image_height = 96;
};

/// Geometry of the gripper, shared by the MJCF and the controller.
struct GripperGeometry {
  static constexpr double kFingerTravel = 0.04;  ///< opening of one finger at g = 1 (m)
  static constexpr double kTcpOffset = 0.075;    ///< tool centre point below the gripper body (m)
};

/// The MJCF text of a scene (tabletop at z = 0, robot on the -y side, person on the +y side).
[[nodiscard]] std::string scene_mjcf(const SceneSpec& spec);

/// A compiled scene and the ids of everything tandem drives or reads.
class Scene {
 public:
  /// Compiles the scene; throws ConfigError with MuJoCo's message when it does not compile.
  explicit Scene(SceneSpec spec);

  /// The compiled model (constant; episodes own their mjData).
  [[nodiscard]] const mjModel* model() const { return model_.get(); }
  /// What the scene was built from.
  [[nodiscard]] const SceneSpec& spec() const { return spec_; }

  int gripper_body = -1;            ///< the free gripper body
  int gripper_mocap = -1;           ///< mocap index of the gripper's target
  int tcp_site = -1;                ///< tool centre point between the fingertips
  int finger_joint_qpos[2]{};       ///< qpos addresses of the two finger slides
  int finger_geoms[2]{};            ///< the fingertip geoms
  int hand_mocap[2]{};              ///< mocap indices of the left and right hand
  int hand_body[2]{};               ///< body ids of the hands
  std::vector<int> object_body;     ///< per object: body id
  std::vector<int> object_qpos;     ///< per object: qpos address of its free joint
  std::vector<int> object_dof;      ///< per object: qvel address of its free joint
  std::vector<int> object_geom;     ///< per object: its geom
  std::vector<bool> is_robot_geom;  ///< per geom: part of the gripper
  std::vector<int> geom_hand;       ///< per geom: 0 left hand, 1 right hand, -1 neither

  /// Index of the object called `name`, or -1.
  [[nodiscard]] int object_index(const std::string& name) const;

 private:
  SceneSpec spec_;
  std::unique_ptr<mjModel, void (*)(mjModel*)> model_;
};

}  // namespace tandem::sim
