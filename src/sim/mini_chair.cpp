#include "tandem/sim/mini_chair.hpp"

namespace tandem::sim {

namespace {
const Eigen::Vector3d kMounts[2] = {{-0.10, 0.30, 0.0}, {0.10, 0.30, 0.0}};
const Eigen::Vector3d kToolPutDown[2] = {{-0.27, 0.30, 0.012}, {0.27, 0.30, 0.012}};
}  // namespace

const Eigen::Vector3d& MiniChair::mount(int part) { return kMounts[part]; }
int MiniChair::screwdriver_for(int part) {
  return part == kSeat ? kSeatScrewdriver : kBackScrewdriver;
}
int MiniChair::bolts_for(int part) { return part == kSeat ? kSeatBolts : kBackBolts; }

SceneSpec MiniChair::scene(int image_width, int image_height) const {
  SceneSpec spec;
  spec.image_width = image_width;
  spec.image_height = image_height;
  const Eigen::Vector3d screwdriver(0.055, 0.011, 0.011);
  const Eigen::Vector3d bolts(0.016, 0.016, 0.016);
  spec.objects = {
      {"seat_screwdriver", screwdriver, {0.85, 0.15, 0.12, 1.0}, 0.08, {-0.22, -0.22}},
      {"back_screwdriver", screwdriver, {0.15, 0.30, 0.85, 1.0}, 0.08, {0.22, -0.22}},
      {"seat_bolts", bolts, {0.95, 0.55, 0.10, 1.0}, 0.05, {-0.10, -0.30}},
      {"back_bolts", bolts, {0.10, 0.75, 0.80, 1.0}, 0.05, {0.10, -0.30}},
  };
  spec.fixtures = {
      {"chair_base", {0.0, 0.36, 0.01}, {0.16, 0.05, 0.01}, {0.55, 0.40, 0.25, 1.0}},
      {"seat_mount",
       kMounts[kSeat] + Eigen::Vector3d(0, 0, 0.004),
       {0.05, 0.04, 0.004},
       {0.85, 0.45, 0.40, 1.0}},
      {"back_mount",
       kMounts[kBack] + Eigen::Vector3d(0, 0, 0.004),
       {0.05, 0.04, 0.004},
       {0.40, 0.50, 0.85, 1.0}},
      {"tool_tray", {0.0, -0.25, 0.001}, {0.30, 0.08, 0.001}, {0.35, 0.35, 0.38, 1.0}},
  };
  return spec;
}

std::vector<ScriptStep> MiniChair::idle_script() const {
  ScriptStep work;
  work.kind = ScriptStep::Kind::kKeepWorking;
  work.hand = 1;
  work.place = kMounts[kSeat];
  return {work};
}

EpisodePlan MiniChair::plan(Rng& rng) const { return plan(rng.uniform() < 0.5); }

EpisodePlan MiniChair::plan(bool seat_first) const {
  EpisodePlan p;
  p.intent = seat_first ? "seat first" : "back first";
  const int first = seat_first ? kSeat : kBack;
  const int second = 1 - first;
  using Kind = TaskStep::Kind;
  p.steps = {{Kind::kDeliver, {screwdriver_for(first)}, 1},
             {Kind::kDeliver, {bolts_for(first)}, 0},
             {Kind::kDeliver, {screwdriver_for(second)}, 1},
             {Kind::kDeliver, {bolts_for(second)}, 0},
             {Kind::kTakeBack, {screwdriver_for(first)}, 1},
             {Kind::kTakeBack, {screwdriver_for(second)}, 1}};
  std::vector<ScriptStep>& s = p.script;
  const auto add = [&s](ScriptStep::Kind kind, int hand, int object, const Eigen::Vector3d& place) {
    ScriptStep step;
    step.kind = kind;
    step.hand = hand;
    step.object = object;
    step.place = place;
    s.push_back(step);
  };
  using Script = ScriptStep::Kind;
  for (const int part : {first, second}) {
    add(Script::kWork, 1, -1, kMounts[part]);  // positioning the part: shows which one
    add(Script::kRequest, 1, screwdriver_for(part), Eigen::Vector3d::Zero());
    add(Script::kWork, 1, -1, kMounts[part]);
    add(Script::kRequest, 0, bolts_for(part), Eigen::Vector3d::Zero());
    add(Script::kWork, 1, -1, kMounts[part]);  // driving the bolts
    add(Script::kPutDown, 0, bolts_for(part), kMounts[part] + Eigen::Vector3d(0.0, 0.03, 0.016));
    add(Script::kPutDown, 1, screwdriver_for(part), kToolPutDown[part]);
  }
  for (const int part : {first, second})
    add(Script::kHandBack, 1, screwdriver_for(part), Eigen::Vector3d::Zero());
  return p;
}

}  // namespace tandem::sim
