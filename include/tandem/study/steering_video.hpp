#pragma once
// Steering made visible (docs/studies.md "steering-video"): an unsteered and a steered idle trial
// side by side in one WebM, the M predicted chunks of every query drawn in the scene, the
// commanded one highlighted and the active basin shown.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "tandem/core/action.hpp"
#include "tandem/core/robot_state.hpp"
#include "tandem/runtime/chunk_policy.hpp"
#include "tandem/sim/renderer.hpp"
#include "tandem/steering/basins.hpp"

namespace tandem {

/// The video's two trials and how they are drawn.
struct SteeringVideoConfig {
  std::filesystem::path policy;  ///< run directory or checkpoint (Mini-Chair)
  std::filesystem::path basins;  ///< the policy's basins (steering, and the sphere drawn)
  std::string profile = "train-1";
  std::string population;  ///< when set, the person is the population's first
  int t_exec = 16;         ///< T_a of both trials
  int particles = 16;      ///< M; the unsteered trial shows M base samples of each query
  double speed = 1.5;
  double duration_s = 20.0;  ///< simulated seconds per trial
  std::uint64_t seed = 0;    ///< both trials' seed (the same person, the same simulator draws)
  int width = 320;           ///< pixels of each half (even)
  int height = 240;
  int fps = 10;
  /// Throws ConfigError naming the option when a value is out of range.
  void validate() const;
};

/// One trial of the video, as measured.
struct SteeringVideoTrial {
  std::string condition;  ///< "speed" (unsteered) or "speed+steer+pull"
  double drift_m = 0.0;
  int false_commitments = 0;
  int chunks = 0;  ///< policy queries
  int frames = 0;  ///< video frames rendered
};

/// The chunks of one query as drawn: absolute positions, the commanded one separately.
struct ShownChunks {
  std::vector<Eigen::MatrixX3d> candidates;  ///< each T_p x 3 (m)
  Eigen::MatrixX3d commanded;                ///< the chunk the executor got (pulled if pulled)
};

/// The markers of `shown` and of the basin nearest `tcp`: thin blue paths for the candidates, a
/// thick orange one with an end sphere for the commanded chunk, a translucent green sphere of
/// radius R_j for the basin.
[[nodiscard]] std::vector<sim::Marker> steering_markers(const ShownChunks& shown,
                                                        const Basins& basins,
                                                        const Eigen::Vector3d& tcp);

/// A ChunkPolicy that records what another decided, for drawing. When the policy returns no
/// particles (unsteered), it also draws `samples - 1` more chunks of the same query with its own
/// generator, so the trial itself is exactly the unsteered one.
class ShowingPolicy final : public ChunkPolicy {
 public:
  ShowingPolicy(ChunkPolicy& policy, int samples, std::uint64_t seed);
  [[nodiscard]] ActionMask mask() const override { return policy_.mask(); }
  [[nodiscard]] int horizon() const override { return policy_.horizon(); }
  [[nodiscard]] std::vector<Camera> cameras() const override { return policy_.cameras(); }
  [[nodiscard]] ChunkDecision decide(const std::deque<ObservationFrame>& history,
                                     const ChunkContext& context, Rng& rng) override;
  /// The latest query's chunks (empty before the first).
  [[nodiscard]] const ShownChunks& latest() const { return latest_; }

 private:
  ChunkPolicy& policy_;
  int samples_;
  Rng rng_;
  ShownChunks latest_;
};

/// Runs both trials and writes steering.webm (unsteered left, steered right), poster.png and
/// index.html (with summary.md) into `out`; `progress` sees (trials done, 2). Throws
/// ConfigError for bad options and what the trials throw.
std::vector<SteeringVideoTrial> write_steering_video(
    const SteeringVideoConfig& config, const std::filesystem::path& out,
    const std::function<void(int, int)>& progress = {});

}  // namespace tandem
