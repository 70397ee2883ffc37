#include "tandem/sim/mini_chair.hpp"

namespace tandem::sim::mini_chair {

const Layout& layout() {
  static const Layout l;
  return l;
}

const char* part_name(int part) { return part == kSeat ? "seat" : "back"; }
int screwdriver_for(int part) { return part == kSeat ? kSeatScrewdriver : kBackScrewdriver; }
int bolts_for(int part) { return part == kSeat ? kSeatBolts : kBackBolts; }

SceneSpec scene(int image_width, int image_height) {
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
  const Layout& l = layout();
  spec.fixtures = {
      {"chair_base", {0.0, 0.36, 0.01}, {0.16, 0.05, 0.01}, {0.55, 0.40, 0.25, 1.0}},
      {"seat_mount",
       l.mount[kSeat] + Eigen::Vector3d(0, 0, 0.004),
       {0.05, 0.04, 0.004},
       {0.85, 0.45, 0.40, 1.0}},
      {"back_mount",
       l.mount[kBack] + Eigen::Vector3d(0, 0, 0.004),
       {0.05, 0.04, 0.004},
       {0.40, 0.50, 0.85, 1.0}},
      {"tool_tray", {0.0, -0.25, 0.001}, {0.30, 0.08, 0.001}, {0.35, 0.35, 0.38, 1.0}},
  };
  return spec;
}

std::vector<TaskStep> steps(bool seat_first) {
  const int first = seat_first ? kSeat : kBack;
  const int second = 1 - first;
  return {{TaskStep::Kind::kDeliver, screwdriver_for(first), 1},
          {TaskStep::Kind::kDeliver, bolts_for(first), 0},
          {TaskStep::Kind::kDeliver, screwdriver_for(second), 1},
          {TaskStep::Kind::kDeliver, bolts_for(second), 0},
          {TaskStep::Kind::kTakeBack, screwdriver_for(first), 1},
          {TaskStep::Kind::kTakeBack, screwdriver_for(second), 1}};
}

std::vector<ScriptStep> script(bool seat_first) {
  const Layout& l = layout();
  std::vector<ScriptStep> s;
  const auto work = [&](int part) {
    ScriptStep w;
    w.kind = ScriptStep::Kind::kWork;
    w.place = l.mount[part];
    s.push_back(w);
  };
  const auto request = [&](int hand, int object) {
    ScriptStep r;
    r.kind = ScriptStep::Kind::kRequest;
    r.hand = hand;
    r.object = object;
    s.push_back(r);
  };
  const auto put_down = [&](int hand, int object, const Eigen::Vector3d& place) {
    ScriptStep p;
    p.kind = ScriptStep::Kind::kPutDown;
    p.hand = hand;
    p.object = object;
    p.place = place;
    s.push_back(p);
  };
  for (const int part : {seat_first ? kSeat : kBack, seat_first ? kBack : kSeat}) {
    work(part);  // positioning the part: shows which one
    request(1, screwdriver_for(part));
    work(part);
    request(0, bolts_for(part));
    work(part);  // driving the bolts
    put_down(0, bolts_for(part), l.mount[part] + Eigen::Vector3d(0.0, 0.03, 0.016));
    put_down(1, screwdriver_for(part), l.tool_put_down[part]);
  }
  for (const int part : {seat_first ? kSeat : kBack, seat_first ? kBack : kSeat}) {
    ScriptStep h;
    h.kind = ScriptStep::Kind::kHandBack;
    h.hand = 1;
    h.object = screwdriver_for(part);
    s.push_back(h);
  }
  return s;
}

}  // namespace tandem::sim::mini_chair
