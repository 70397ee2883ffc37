#pragma once
// Abstract Assembly (paper Sec. 4): the person places red, blue or purple blocks into four slots
// from left to right; after each, the robot places a block of the same colour in its own slot,
// either colour for purple (a multimodal choice). No physical contact.

#include "tandem/sim/task.hpp"

namespace tandem::sim {

/// Abstract Assembly. The latent intent is the sequence of colours the person will place.
class AbstractAssembly final : public Task {
 public:
  enum Colour : int { kRed = 0, kBlue = 1, kPurple = 2 };
  /// The person's blocks: two of each colour, items 0-5 (colour = item / 2).
  static constexpr int kPersonBlocks = 6;
  /// The robot's blocks: three red (items 6-8) and three blue (items 9-11).
  static constexpr int kRobotBlocksPerColour = 3;
  static constexpr int kSlots = 4;

  [[nodiscard]] std::string name() const override { return "abstract-assembly"; }
  [[nodiscard]] double time_limit() const override { return 180.0; }  // paper: 3 minutes
  [[nodiscard]] SceneSpec scene(int image_width, int image_height) const override;
  [[nodiscard]] const TaskLayout& layout() const override;
  [[nodiscard]] EpisodePlan plan(Rng& rng) const override;

  /// Colour of an item (robot blocks are red or blue).
  [[nodiscard]] static int colour_of(int item);
  /// Items of the robot's blocks of a colour.
  [[nodiscard]] static std::vector<int> robot_blocks(int colour);
  /// Where the person's and the robot's slot i are (block centres at rest).
  [[nodiscard]] static Eigen::Vector3d person_slot(int i);
  [[nodiscard]] static Eigen::Vector3d robot_slot(int i);
  /// Half the edge of a block.
  static constexpr double kBlockHalf = 0.018;

 private:
  static std::string fmt_name(const char* who, int colour, int k);
};

}  // namespace tandem::sim
