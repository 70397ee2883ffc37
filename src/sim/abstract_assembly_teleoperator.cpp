#include <algorithm>

#include "src/sim/teleoperators.hpp"

namespace tandem::sim {

void AbstractAssemblyTeleoperator::start(const Env& env) {
  layout_ = env.task().layout();
  slot_ = 0;
  carrying_ = -1;
  used_.clear();
  last_positions_.clear();
}

int AbstractAssemblyTeleoperator::person_block_in_slot(const Observation& o, int slot) const {
  const Eigen::Vector3d target = AbstractAssembly::person_slot(slot);
  for (int b = 0; b < AbstractAssembly::kPersonBlocks; ++b) {
    const Eigen::Vector3d& p = o.objects[static_cast<std::size_t>(b)].position;
    const bool in_slot = (p.head<2>() - target.head<2>()).norm() < 0.025 && p.z() < 0.03;
    // resting: it has not moved since the last look
    const bool resting = last_positions_.size() == o.objects.size() &&
                         (p - last_positions_[static_cast<std::size_t>(b)]).norm() < 0.0005;
    if (in_slot && resting) return b;
  }
  return -1;
}

void AbstractAssemblyTeleoperator::decide(const Observation& o, double now) {
  switch (phase_) {
    case TeleopPhase::kHome: {
      if (slot_ >= AbstractAssembly::kSlots) {
        phase_ = TeleopPhase::kDone;
        break;
      }
      const int block = person_block_in_slot(o, slot_);
      if (react(block >= 0, now)) {
        int colour = AbstractAssembly::colour_of(block);
        const auto left = [&](int c) {
          const std::vector<int> items = AbstractAssembly::robot_blocks(c);
          return std::count_if(items.begin(), items.end(), [&](int i) {
            return std::find(used_.begin(), used_.end(), i) == used_.end();
          });
        };
        if (colour == AbstractAssembly::kPurple) {
          // either colour is right: take the one with more blocks left, ties at random
          const auto red = left(AbstractAssembly::kRed);
          const auto blue = left(AbstractAssembly::kBlue);
          colour = red > blue             ? AbstractAssembly::kRed
                   : blue > red           ? AbstractAssembly::kBlue
                   : rng_.uniform() < 0.5 ? AbstractAssembly::kRed
                                          : AbstractAssembly::kBlue;
        }
        for (int item : AbstractAssembly::robot_blocks(colour)) {
          if (std::find(used_.begin(), used_.end(), item) == used_.end()) {
            carrying_ = item;
            break;
          }
        }
        used_.push_back(carrying_);
        plan(fetch_waypoints(carrying_), now);
        phase_ = TeleopPhase::kFetch;
      }
      break;
    }
    case TeleopPhase::kFetch:
      if (holding(o, carrying_)) {
        std::vector<Waypoint> place = place_waypoints(AbstractAssembly::robot_slot(slot_));
        place.push_back({layout_.robot_home, 1.0, 0.0, true});
        plan(std::move(place), now);
        phase_ = TeleopPhase::kPlace;
      } else {
        plan(regrasp_waypoints(carrying_), now);
      }
      break;
    case TeleopPhase::kPlace:
      ++slot_;
      carrying_ = -1;
      phase_ = TeleopPhase::kHome;
      break;
    default:
      break;
  }
  last_positions_.clear();
  for (const EePose& p : o.objects) last_positions_.push_back(p.position);
}

}  // namespace tandem::sim
