#pragma once
// Mini-Chair (paper Sec. 4): the person attaches the seat and the back to the chair base; the
// robot reads which part the person works on, hands over the matching screwdriver and bolts, and
// takes both screwdrivers back at the end.

#include "tandem/sim/task.hpp"

namespace tandem::sim {

/// Mini-Chair. The latent intent is which part comes first.
class MiniChair final : public Task {
 public:
  /// Items, in scene order.
  enum Item : int { kSeatScrewdriver = 0, kBackScrewdriver, kSeatBolts, kBackBolts };
  /// Parts, in the order of mounts().
  enum Part : int { kSeat = 0, kBack = 1 };

  [[nodiscard]] std::string name() const override { return "mini-chair"; }
  [[nodiscard]] double time_limit() const override { return 360.0; }  // paper: 6 minutes
  [[nodiscard]] SceneSpec scene(int image_width, int image_height) const override;
  [[nodiscard]] EpisodePlan plan(Rng& rng) const override;
  [[nodiscard]] int idle_item() const override { return kSeatScrewdriver; }
  /// Positioning the seat for good: the demonstrations' context just before the person asks for
  /// the seat screwdriver, without the request.
  [[nodiscard]] std::vector<ScriptStep> idle_script() const override;

  /// The plan for a given order (seat first or back first).
  [[nodiscard]] EpisodePlan plan(bool seat_first) const;
  /// Where the seat and the back are assembled.
  [[nodiscard]] static const Eigen::Vector3d& mount(int part);
  /// The screwdriver and the bolts a part needs.
  [[nodiscard]] static int screwdriver_for(int part);
  [[nodiscard]] static int bolts_for(int part);
};

}  // namespace tandem::sim
