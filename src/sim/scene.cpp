#include "tandem/sim/scene.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>

#include "tandem/core/error.hpp"

namespace tandem::sim {

namespace {

std::string vec(const Eigen::Ref<const Eigen::VectorXd>& v) {
  std::string s;
  for (Eigen::Index i = 0; i < v.size(); ++i) s += fmt::format("{}{:.6g}", i ? " " : "", v[i]);
  return s;
}

// collision bits: 1 = table and objects, 2 = hands; the robot collides with both, hands only
// with the robot (so a hand never knocks an object it is not holding)
constexpr const char* kRobotContact = R"(contype="3" conaffinity="3")";
constexpr const char* kHandContact = R"(contype="2" conaffinity="2")";
constexpr const char* kWorldContact = R"(contype="1" conaffinity="1")";

}  // namespace

std::string scene_mjcf(const SceneSpec& spec) {
  std::string objects;
  for (const ObjectSpec& o : spec.objects) {
    objects += fmt::format(
        R"(    <body name="obj_{0}" pos="{1:.6g} {2:.6g} {3:.6g}">
      <freejoint name="obj_{0}"/>
      <geom name="obj_{0}" type="box" size="{4}" rgba="{5}" mass="{6:.6g}" friction="1.2 0.01 0.001" {7}/>
    </body>
)",
        o.name, o.home.x(), o.home.y(), o.half_size.z() + 0.0005, vec(o.half_size), vec(o.rgba),
        o.mass, kWorldContact);
  }
  std::string fixtures;
  for (const FixtureSpec& f : spec.fixtures) {
    fixtures += fmt::format(
        R"(    <geom name="fix_{}" type="box" pos="{}" size="{}" rgba="{}" {}/>
)",
        f.name, vec(f.position), vec(f.half_size), vec(f.rgba), kWorldContact);
  }
  std::string hands;
  for (const char* side : {"left", "right"}) {
    hands += fmt::format(
        R"(    <body name="hand_{0}" mocap="true" pos="0 0.4 0.03">
      <geom name="hand_{0}_palm" type="box" size="0.04 0.045 0.012" rgba="0.93 0.76 0.62 1" {1}/>
      <geom name="hand_{0}_fingers" type="capsule" fromto="0 -0.045 0 0 -0.085 0" size="0.011" rgba="0.93 0.76 0.62 1" {1}/>
      <geom name="hand_{0}_thumb" type="capsule" fromto="0.035 -0.01 0.012 0.055 -0.04 0.012" size="0.009" rgba="0.93 0.76 0.62 1" {1}/>
    </body>
)",
        side, kHandContact);
  }
  return fmt::format(
      R"(<mujoco model="tandem">
  <compiler autolimits="true" angle="radian"/>
  <option timestep="0.005" gravity="0 0 -9.81"/>
  <visual>
    <global offwidth="{0}" offheight="{1}"/>
    <quality shadowsize="0"/>
  </visual>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="box" pos="0 0 -0.02" size="0.7 0.6 0.02" rgba="0.82 0.78 0.70 1" {2}/>
    <camera name="scene" pos="0.72 0.02 0.42" xyaxes="0 1 0 -0.447 0 0.894" fovy="58"/>
{3}{4}    <body name="gripper_target" mocap="true" pos="0 -0.15 0.32"/>
    <body name="gripper" pos="0 -0.15 0.32">
      <freejoint name="gripper"/>
      <geom name="gripper_palm" type="box" size="0.05 0.02 0.012" rgba="0.25 0.25 0.28 1" mass="0.6" {5}/>
      <geom name="gripper_wrist" type="cylinder" fromto="0 0 0.012 0 0 0.06" size="0.025" rgba="0.3 0.3 0.33 1" mass="0.3" {5}/>
      <site name="tcp" pos="0 0 -{6}" size="0.004" rgba="1 0 0 0.5"/>
      <camera name="wrist" pos="0 -0.06 0.03" xyaxes="1 0 0 0 0.87 0.5" fovy="70"/>
      <body name="finger_left" pos="0 0.006 -0.045">
        <joint name="finger_left" type="slide" axis="0 1 0" range="0 {7}" damping="20"/>
        <geom name="finger_left" type="box" size="0.012 0.004 0.035" rgba="0.2 0.2 0.2 1" mass="0.05" friction="1.5 0.01 0.001" {5}/>
      </body>
      <body name="finger_right" pos="0 -0.006 -0.045">
        <joint name="finger_right" type="slide" axis="0 -1 0" range="0 {7}" damping="20"/>
        <geom name="finger_right" type="box" size="0.012 0.004 0.035" rgba="0.2 0.2 0.2 1" mass="0.05" friction="1.5 0.01 0.001" {5}/>
      </body>
    </body>
{8}  </worldbody>
  <equality>
    <weld body1="gripper_target" body2="gripper" solref="0.01 1"/>
  </equality>
  <actuator>
    <position name="finger_left" joint="finger_left" kp="200" ctrlrange="0 {7}"/>
    <position name="finger_right" joint="finger_right" kp="200" ctrlrange="0 {7}"/>
  </actuator>
</mujoco>
)",
      std::max(spec.image_width, kMaxViewWidth), std::max(spec.image_height, kMaxViewHeight),
      kWorldContact, fixtures, objects, kRobotContact, GripperGeometry::kTcpOffset,
      GripperGeometry::kFingerTravel, hands);
}

Scene::Scene(SceneSpec spec) : spec_(std::move(spec)), model_(nullptr, mj_deleteModel) {
  if (spec_.image_width < 1 || spec_.image_height < 1 || spec_.image_width > 4096 ||
      spec_.image_height > 4096) {
    throw ConfigError(fmt::format("scene: image size must be 1..4096 pixels, got {} x {}",
                                  spec_.image_width, spec_.image_height));
  }
  const std::string xml = scene_mjcf(spec_);
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const char* file = "tandem_scene.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), file, static_cast<int>(xml.size())) != 0) {
    throw ConfigError("scene: cannot create the in-memory MJCF file");
  }
  const int index = mj_findFileVFS(vfs.get(), file);
  std::copy(xml.begin(), xml.end(), static_cast<char*>(vfs->filedata[index]));
  std::array<char, 1024> error{};
  model_.reset(mj_loadXML(file, vfs.get(), error.data(), static_cast<int>(error.size())));
  mj_deleteVFS(vfs.get());
  if (!model_) throw ConfigError(fmt::format("scene: MuJoCo rejected the MJCF: {}", error.data()));

  const mjModel* m = model_.get();
  const auto id = [m](int type, const std::string& name) {
    const int i = mj_name2id(m, type, name.c_str());
    if (i < 0) throw ConfigError(fmt::format("scene: no '{}' in the compiled model", name));
    return i;
  };
  gripper_body = id(mjOBJ_BODY, "gripper");
  gripper_mocap = m->body_mocapid[id(mjOBJ_BODY, "gripper_target")];
  tcp_site = id(mjOBJ_SITE, "tcp");
  finger_joint_qpos[0] = m->jnt_qposadr[id(mjOBJ_JOINT, "finger_left")];
  finger_joint_qpos[1] = m->jnt_qposadr[id(mjOBJ_JOINT, "finger_right")];
  finger_geoms[0] = id(mjOBJ_GEOM, "finger_left");
  finger_geoms[1] = id(mjOBJ_GEOM, "finger_right");
  const char* sides[2] = {"left", "right"};
  for (int h = 0; h < 2; ++h) {
    hand_body[h] = id(mjOBJ_BODY, fmt::format("hand_{}", sides[h]));
    hand_mocap[h] = m->body_mocapid[hand_body[h]];
  }
  for (const ObjectSpec& o : spec_.objects) {
    const int body = id(mjOBJ_BODY, "obj_" + o.name);
    const int joint = id(mjOBJ_JOINT, "obj_" + o.name);
    object_body.push_back(body);
    object_qpos.push_back(m->jnt_qposadr[joint]);
    object_dof.push_back(m->jnt_dofadr[joint]);
    object_geom.push_back(id(mjOBJ_GEOM, "obj_" + o.name));
  }
  is_robot_geom.assign(static_cast<std::size_t>(m->ngeom), false);
  geom_hand.assign(static_cast<std::size_t>(m->ngeom), -1);
  for (int g = 0; g < m->ngeom; ++g) {
    const int body = m->geom_bodyid[g];
    if (body == gripper_body || m->body_parentid[body] == gripper_body) {
      is_robot_geom[static_cast<std::size_t>(g)] = true;
    }
    for (int h = 0; h < 2; ++h) {
      if (body == hand_body[h]) geom_hand[static_cast<std::size_t>(g)] = h;
    }
  }
}

int Scene::object_index(const std::string& name) const {
  for (std::size_t i = 0; i < spec_.objects.size(); ++i) {
    if (spec_.objects[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace tandem::sim
