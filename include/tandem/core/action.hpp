#pragma once
// Actions, action chunks and the per-dimension delta/absolute mask (SPEC §2).

#include <array>
#include <string>

#include "tandem/core/robot_state.hpp"

namespace tandem {

/// A chunk of T_p actions, one row per step, columns in the order of StateIndex.
using ActionChunk = Eigen::Matrix<double, Eigen::Dynamic, kStateDim, Eigen::RowMajor>;

/// Which action dimensions are deltas relative to the current state (openpi's DeltaActions mask);
/// the others are absolute targets.
class ActionMask {
 public:
  /// Every dimension absolute.
  ActionMask() = default;
  /// Explicit mask, true = delta.
  explicit ActionMask(const std::array<bool, kStateDim>& delta) : delta_(delta) {}
  /// The paper's pi0.5 layout: delta position, absolute quaternion, absolute gripper.
  [[nodiscard]] static ActionMask delta_position();

  /// True when dimension i is a delta.
  [[nodiscard]] bool is_delta(int i) const { return delta_[static_cast<std::size_t>(i)]; }
  /// True when the position dimensions (x, y, z) are deltas.
  [[nodiscard]] bool position_is_delta() const;
  /// The mask as text, e.g. "delta: x y z".
  [[nodiscard]] std::string describe() const;

  bool operator==(const ActionMask&) const = default;

 private:
  std::array<bool, kStateDim> delta_{};
};

/// The chunk with every delta dimension turned into an absolute target: a_abs = a + ref on delta
/// dimensions, where ref is the state of the observation the chunk was predicted from.
[[nodiscard]] ActionChunk to_absolute(const ActionChunk& chunk, const ActionMask& mask,
                                      const RobotState& reference);

/// The inverse of to_absolute: absolute targets back to the mask's action space.
[[nodiscard]] ActionChunk to_relative(const ActionChunk& absolute, const ActionMask& mask,
                                      const RobotState& reference);

/// pos(a_h): the absolute end-effector position of step h of a chunk in the mask's action space.
[[nodiscard]] Eigen::Vector3d absolute_position(const ActionChunk& chunk, int h,
                                                const ActionMask& mask,
                                                const RobotState& reference);

}  // namespace tandem
