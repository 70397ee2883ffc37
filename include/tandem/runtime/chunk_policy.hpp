#pragma once
// What a robot observes and what a chunking policy answers, independent of where either runs.

#include <Eigen/Core>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tandem/control/executor.hpp"
#include "tandem/core/action.hpp"
#include "tandem/core/image.hpp"
#include "tandem/core/random.hpp"
#include "tandem/core/robot_state.hpp"

namespace tandem {

/// Camera images of one frame that are made when first read: a simulator renders only the frames
/// a policy reads, since rendering every tick costs more than the policy (docs/policies.md).
class DeferredImages {
 public:
  virtual ~DeferredImages() = default;
  /// The image of `key` (<camera>_image), made on the first call; nullptr for a camera it does
  /// not have.
  [[nodiscard]] virtual const Image* get(const std::string& key) const = 0;
};

/// One observation: the robot's measured state, the dataset's low-dimensional keys, camera images
/// and, where a tracker reports them, the person's hands.
struct ObservationFrame {
  double time = 0.0;  ///< when it was measured, on the robot's clock (s)
  RobotState robot;
  std::map<std::string, Eigen::VectorXf> features;  ///< eef_pos, hand_left_pos, <object>_pos, ...
  std::map<std::string, Image> images;              ///< <camera>_image, taken with the frame
  /// Makes the <camera>_image keys that `images` lacks; null when `images` holds them all.
  std::shared_ptr<const DeferredImages> deferred_images;
  std::vector<Eigen::Vector3d> hands;  ///< the person's hands (m); empty without a tracker

  /// The image of `key` from `images` or else `deferred_images`; nullptr when neither has it.
  [[nodiscard]] const Image* image(const std::string& key) const {
    const auto it = images.find(key);
    if (it != images.end()) return &it->second;
    return deferred_images ? deferred_images->get(key) : nullptr;
  }
};

/// A camera a policy reads, at the image size it was trained on.
struct Camera {
  std::string name;  ///< e.g. "scene", "wrist"; frames carry its images as <name>_image
  int height = 0;    ///< pixels
  int width = 0;
  bool operator==(const Camera&) const = default;
};

/// What a policy returned for one request, and why.
struct ChunkDecision {
  ActionChunk chunk;     ///< T_p x 8 in the policy's action space
  double reward = -1.0;  ///< steering reward of the chosen particle (-1: not steered)
  int active_basin = -1;
  double pull_weight = 0.0;
  /// The chunks the choice was made among (steering's final particles, BID's candidates), in
  /// the policy's action space and unpulled; empty when one chunk was sampled. For displays.
  std::vector<ActionChunk> particles;
  /// The state the chunk's deltas are relative to when it is not the observation's (state
  /// roll-forward conditions on ChunkContext::execution_state).
  std::optional<RobotState> reference;
};

/// Anything that maps an observation history to an action chunk: a trained policy with optional
/// steering, a remote openpi server, or a scripted stand-in in tests.
class ChunkPolicy {
 public:
  virtual ~ChunkPolicy() = default;
  /// The delta/absolute mask of the returned chunks.
  [[nodiscard]] virtual ActionMask mask() const = 0;
  /// T_p.
  [[nodiscard]] virtual int horizon() const = 0;
  /// Cameras whose images the policy needs in every frame, each at its trained size.
  [[nodiscard]] virtual std::vector<Camera> cameras() const { return {}; }
  /// A chunk for `history` (oldest first, newest = the current observation), knowing what the
  /// executor has committed to (`context`; RTC, BID and state roll-forward use it).
  [[nodiscard]] virtual ChunkDecision decide(const std::deque<ObservationFrame>& history,
                                             const ChunkContext& context, Rng& rng) = 0;
};

}  // namespace tandem
