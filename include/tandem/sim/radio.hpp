#pragma once
// Radio (paper Sec. 4): a long assembly. The robot hands over the screwdriver, eight parts one by
// one, makes two placements of its own in between (the speaker ring, the back cover) when the
// person rests their hands, and takes the screwdriver back at the end.

#include "tandem/sim/task.hpp"

namespace tandem::sim {

/// Radio. Its steps come in a fixed order; the latent part is all timing.
class Radio final : public Task {
 public:
  /// Items: the screwdriver, parts 1-8, the speaker ring and the back cover.
  static constexpr int kScrewdriver = 0;
  static constexpr int kParts = 8;
  static constexpr int kSpeakerRing = 9;
  static constexpr int kBackCover = 10;

  [[nodiscard]] std::string name() const override { return "radio"; }
  [[nodiscard]] double time_limit() const override { return 600.0; }  // paper: 10 minutes
  [[nodiscard]] SceneSpec scene(int image_width, int image_height) const override;
  [[nodiscard]] EpisodePlan plan(Rng& rng) const override;
};

}  // namespace tandem::sim
