#include "tandem/sim/abstract_assembly.hpp"

#include <algorithm>
#include <numeric>

namespace tandem::sim {

namespace {
constexpr double kSlotX[AbstractAssembly::kSlots] = {-0.15, -0.05, 0.05, 0.15};
constexpr const char* kColourNames[3] = {"red", "blue", "purple"};
const Eigen::Vector4d kColours[3] = {
    {0.85, 0.12, 0.12, 1}, {0.12, 0.25, 0.85, 1}, {0.55, 0.15, 0.70, 1}};
}  // namespace

int AbstractAssembly::colour_of(int item) {
  if (item < kPersonBlocks) return item / 2;
  return (item - kPersonBlocks) / kRobotBlocksPerColour;
}

std::vector<int> AbstractAssembly::robot_blocks(int colour) {
  std::vector<int> items;
  for (int k = 0; k < kRobotBlocksPerColour; ++k) {
    items.push_back(kPersonBlocks + colour * kRobotBlocksPerColour + k);
  }
  return items;
}

Eigen::Vector3d AbstractAssembly::person_slot(int i) { return {kSlotX[i], 0.24, kBlockHalf}; }
Eigen::Vector3d AbstractAssembly::robot_slot(int i) { return {kSlotX[i], 0.06, kBlockHalf}; }

const TaskLayout& AbstractAssembly::layout() const {
  static const TaskLayout l = [] {
    TaskLayout t;
    t.wait_pose = t.robot_home;  // a sequential task: the robot waits at home
    return t;
  }();
  return l;
}

SceneSpec AbstractAssembly::scene(int image_width, int image_height) const {
  SceneSpec spec;
  spec.image_width = image_width;
  spec.image_height = image_height;
  const Eigen::Vector3d cube = Eigen::Vector3d::Constant(kBlockHalf);
  for (int b = 0; b < kPersonBlocks; ++b) {
    const int colour = b / 2;
    spec.objects.push_back(
        {fmt_name("person", colour, b % 2), cube, kColours[colour], 0.04, {-0.25 + 0.1 * b, 0.50}});
  }
  for (int colour : {kRed, kBlue}) {
    for (int k = 0; k < kRobotBlocksPerColour; ++k) {
      const double x = colour == kRed ? -0.25 + 0.07 * k : 0.11 + 0.07 * k;
      spec.objects.push_back(
          {fmt_name("robot", colour, k), cube, kColours[colour], 0.04, {x, -0.26}});
    }
  }
  spec.fixtures = {
      {"person_slots", {0.0, 0.24, 0.001}, {0.21, 0.035, 0.001}, {0.75, 0.72, 0.60, 1.0}},
      {"robot_slots", {0.0, 0.06, 0.001}, {0.21, 0.035, 0.001}, {0.60, 0.62, 0.70, 1.0}},
      {"person_tray", {0.0, 0.50, 0.001}, {0.30, 0.04, 0.001}, {0.35, 0.35, 0.38, 1.0}},
      {"block_tray", {0.0, -0.26, 0.001}, {0.30, 0.06, 0.001}, {0.35, 0.35, 0.38, 1.0}},
  };
  return spec;
}

std::string AbstractAssembly::fmt_name(const char* who, int colour, int k) {
  return std::string(who) + "_" + kColourNames[colour] + "_" + std::to_string(k);
}

EpisodePlan AbstractAssembly::plan(Rng& rng) const {
  // four of the person's six blocks, in a random order
  std::vector<int> blocks(kPersonBlocks);
  std::iota(blocks.begin(), blocks.end(), 0);
  for (int i = kPersonBlocks - 1; i > 0; --i) {
    std::swap(blocks[static_cast<std::size_t>(i)],
              blocks[rng.below(static_cast<std::uint64_t>(i) + 1)]);
  }
  EpisodePlan p;
  for (int i = 0; i < kSlots; ++i) {
    const int block = blocks[static_cast<std::size_t>(i)];
    const int colour = colour_of(block);
    p.intent += std::string(i ? " " : "") + kColourNames[colour];
    TaskStep step;
    step.kind = TaskStep::Kind::kPlace;
    step.place = robot_slot(i).head<2>();
    if (colour == kPurple) {
      step.objects = robot_blocks(kRed);
      const std::vector<int> blue = robot_blocks(kBlue);
      step.objects.insert(step.objects.end(), blue.begin(), blue.end());
    } else {
      step.objects = robot_blocks(colour);
    }
    p.steps.push_back(step);

    ScriptStep place;
    place.kind = ScriptStep::Kind::kPlace;
    place.hand = -0.25 + 0.1 * block < 0.0 ? 0 : 1;  // the nearer hand
    place.object = block;
    place.place = person_slot(i);
    p.script.push_back(place);
    ScriptStep wait;
    wait.kind = ScriptStep::Kind::kAwaitRobot;
    wait.robot_steps = i + 1;
    p.script.push_back(wait);
  }
  return p;
}

}  // namespace tandem::sim
