#include "tandem/sim/radio.hpp"

#include <string>

namespace tandem::sim {

namespace {
const Eigen::Vector3d kHousing(0.0, 0.32, 0.02);
constexpr double kHousingTop = 0.04;
const char* const kPartNames[Radio::kParts] = {"circuit_board", "battery", "speaker", "knob_left",
                                               "knob_right",    "antenna", "dial",    "screws"};
// where the person puts part k on the housing, and where the robot's placements go
Eigen::Vector3d part_rest(int k, double half_height) {
  return {-0.07 + 0.02 * k, kHousing.y(), kHousingTop + half_height};
}
const Eigen::Vector2d kRingPlace(-0.05, 0.20);
const Eigen::Vector2d kCoverPlace(0.05, 0.20);
}  // namespace

SceneSpec Radio::scene(int image_width, int image_height) const {
  SceneSpec spec;
  spec.image_width = image_width;
  spec.image_height = image_height;
  spec.objects.push_back(
      {"screwdriver", {0.055, 0.011, 0.011}, {0.90, 0.75, 0.10, 1.0}, 0.08, {-0.25, -0.26}});
  for (int k = 0; k < kParts; ++k) {
    const double x = -0.15 + 0.1 * (k % 4);
    const double y = k < 4 ? -0.21 : -0.31;
    const double shade = 0.3 + 0.08 * k;
    spec.objects.push_back({kPartNames[k],
                            {0.016, 0.014, 0.010 + 0.001 * (k % 3)},
                            {shade, 0.55, 1.0 - shade, 1.0},
                            0.04,
                            {x, y}});
  }
  spec.objects.push_back(
      {"speaker_ring", {0.02, 0.02, 0.008}, {0.2, 0.2, 0.2, 1.0}, 0.04, {0.25, -0.21}});
  spec.objects.push_back(
      {"back_cover", {0.02, 0.012, 0.008}, {0.8, 0.8, 0.8, 1.0}, 0.04, {0.25, -0.31}});
  spec.fixtures = {
      {"housing", kHousing, {0.09, 0.05, 0.02}, {0.45, 0.30, 0.20, 1.0}},
      {"parts_tray", {0.0, -0.26, 0.001}, {0.32, 0.09, 0.001}, {0.35, 0.35, 0.38, 1.0}},
  };
  return spec;
}

EpisodePlan Radio::plan(Rng& /*rng*/) const {
  EpisodePlan p;
  p.intent = "fixed order";
  const SceneSpec spec = scene(1, 1);
  using Kind = TaskStep::Kind;
  using Script = ScriptStep::Kind;
  const auto script = [&p](Script kind, int hand, int object, const Eigen::Vector3d& place,
                           int robot_steps = 0) {
    ScriptStep s;
    s.kind = kind;
    s.hand = hand;
    s.object = object;
    s.place = place;
    s.robot_steps = robot_steps;
    p.script.push_back(s);
  };
  const Eigen::Vector3d none = Eigen::Vector3d::Zero();
  p.steps.push_back({Kind::kDeliver, {kScrewdriver}, 1});
  script(Script::kWork, 1, -1, kHousing);
  script(Script::kRequest, 1, kScrewdriver, none);
  for (int k = 0; k < kParts; ++k) {
    const int item = 1 + k;
    p.steps.push_back({Kind::kDeliver, {item}, 0});
    script(Script::kWork, 1, -1, kHousing);
    script(Script::kRequest, 0, item, none);
    script(Script::kWork, 1, -1, kHousing);
    script(Script::kPutDown, 0, item,
           part_rest(k, spec.objects[static_cast<std::size_t>(item)].half_size.z()));
    if (k == 3 || k == 7) {
      // the robot's own step: the person rests their hands and waits for it
      const bool ring = k == 3;
      p.steps.push_back(
          {Kind::kPlace, {ring ? kSpeakerRing : kBackCover}, 1, ring ? kRingPlace : kCoverPlace});
      script(Script::kAwaitRobot, 1, -1, none, static_cast<int>(p.steps.size()));
    }
  }
  p.steps.push_back({Kind::kTakeBack, {kScrewdriver}, 1});
  script(Script::kWork, 1, -1, kHousing);
  script(Script::kHandBack, 1, kScrewdriver, none);
  return p;
}

}  // namespace tandem::sim
