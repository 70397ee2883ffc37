#include "tandem/core/action.hpp"

#include <cmath>

namespace tandem {

ActionMask ActionMask::delta_position() {
  return ActionMask({true, true, true, false, false, false, false, false});
}

bool ActionMask::position_is_delta() const { return delta_[kX] && delta_[kY] && delta_[kZ]; }

std::string ActionMask::describe() const {
  static constexpr std::array<const char*, kStateDim> names = {"x",  "y",  "z",  "qx",
                                                               "qy", "qz", "qw", "g"};
  std::string text = "delta:";
  for (int i = 0; i < kStateDim; ++i) {
    if (is_delta(i)) text += std::string(" ") + names[static_cast<std::size_t>(i)];
  }
  return text == "delta:" ? "all absolute" : text;
}

namespace {
StateVector delta_offset(const ActionMask& mask, const RobotState& reference) {
  const StateVector ref = reference.vector();
  StateVector offset = StateVector::Zero();
  for (int i = 0; i < kStateDim; ++i) {
    if (mask.is_delta(i)) offset[i] = ref[i];
  }
  return offset;
}
}  // namespace

ActionChunk to_absolute(const ActionChunk& chunk, const ActionMask& mask,
                        const RobotState& reference) {
  ActionChunk out = chunk;
  out.rowwise() += delta_offset(mask, reference).transpose();
  return out;
}

ActionChunk to_relative(const ActionChunk& absolute, const ActionMask& mask,
                        const RobotState& reference) {
  ActionChunk out = absolute;
  out.rowwise() -= delta_offset(mask, reference).transpose();
  return out;
}

Eigen::Vector3d absolute_position(const ActionChunk& chunk, int h, const ActionMask& mask,
                                  const RobotState& reference) {
  Eigen::Vector3d p = chunk.row(h).head<3>().transpose();
  for (int i = 0; i < 3; ++i) {
    if (mask.is_delta(i)) p[i] += reference.pose.position[i];
  }
  return p;
}

}  // namespace tandem
