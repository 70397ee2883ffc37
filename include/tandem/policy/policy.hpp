#pragma once
// A trained policy loaded from a checkpoint, bound to one observation at a time as a Sampler.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <vector>

#include "tandem/data/windows.hpp"
#include "tandem/policy/checkpoint.hpp"
#include "tandem/steering/sampler.hpp"

// Declared only, so that users of a Policy (runtime, studies, serving, tools) compile without
// LibTorch's headers (~13 s per translation unit); tandem/policy/networks.hpp defines them.
namespace at {
class Tensor;
}  // namespace at

namespace tandem {

struct ObservationTensors;
class PolicyNetwork;
class PolicyNetworkImpl;

/// One observation as the policy reads it.
struct PolicyObservation {
  FrameMatrix states;               ///< 1 x (H * state_dim) raw values, oldest frame first
  std::vector<ImageSeries> images;  ///< per image key of the config: H frames, oldest first
  RobotState reference;             ///< robot state of the newest frame (the deltas' origin)
};

/// Normalised observation tensors for B observations: `states` is B x (H * state_dim) raw values,
/// each image series holds B * H frames (observation-major). Throws DataError on a shape mismatch
/// or non-finite state.
[[nodiscard]] ObservationTensors observation_tensors(const Normalizer& normalizer, int obs_horizon,
                                                     const FrameMatrix& states,
                                                     const std::vector<ImageSeries>& images);

/// The codec of a policy with `config` and action statistics `actions`: clipping for DiT with
/// clip_sample.
[[nodiscard]] ChunkCodec chunk_codec(const PolicyConfig& config, const Normalizer& actions);

/// The observation of window `index` of `windows`.
[[nodiscard]] PolicyObservation window_observation(const WindowSet& windows, int index,
                                                   const std::vector<std::string>& image_keys);

/// One network evaluation: particles [B, T_p, 8], times [B], encoded observations [B or 1, ...].
using NetworkCall =
    std::function<at::Tensor(const at::Tensor& x, const at::Tensor& t, const at::Tensor& memory)>;

/// A trained DiT or flow policy (EMA weights) with its normalisation statistics:
///
///   Policy policy = Policy::load("runs/dit");
///   auto sampler = policy.bind(observation);   // encodes the observation once
///   ActionChunk chunk = sample_base(*sampler, rng);
class Policy {
 public:
  /// Loads runs/NAME (its latest checkpoint) or a step directory; throws DataError naming the
  /// file when the checkpoint is incomplete, truncated or from another architecture.
  static Policy load(const std::filesystem::path& path);
  /// A policy from in-memory parts (the trainer's EMA network); throws DataError when `meta`
  /// lacks a camera's image size.
  Policy(CheckpointMeta meta, PolicyNetwork network);

  /// A sampler (DDIM or flow Euler) for `observation`; M particles go through the network as one
  /// batch. Throws DataError when the observation's shape does not match the config.
  [[nodiscard]] std::unique_ptr<Sampler> bind(const PolicyObservation& observation) const;
  /// As bind(), with the network evaluated through `call` instead of forward() (ForwardBatch
  /// joins the calls of several samplers into one).
  [[nodiscard]] std::unique_ptr<Sampler> bind(const PolicyObservation& observation,
                                              NetworkCall call) const;
  /// The network's output for particles `x` [B, T_p, 8] at times `t` [B], conditioned on
  /// encoded observations `memory` [B or 1, tokens, E]; inference only, callable from any thread.
  /// A row's output is the same bits whatever other rows share the call where row_linear's
  /// kernel runs (x86-64 with AVX2 and FMA), so ForwardBatch's replies equal one at a time.
  [[nodiscard]] at::Tensor forward(const at::Tensor& x, const at::Tensor& t,
                                   const at::Tensor& memory) const;
  /// The settings the policy was trained with.
  [[nodiscard]] const PolicyConfig& config() const { return meta_->config.policy; }
  /// Checkpoint metadata (normalisation, dataset fingerprint, training curve).
  [[nodiscard]] const CheckpointMeta& meta() const { return *meta_; }
  /// The size of each camera's images (config image_keys order) the policy was trained on.
  [[nodiscard]] const std::vector<ImageSize>& image_sizes() const { return image_sizes_; }
  /// The action mask of the chunks.
  [[nodiscard]] ActionMask mask() const { return config().window.mask; }
  /// The codec between normalised particles and chunks.
  [[nodiscard]] ChunkCodec codec() const;

 private:
  std::shared_ptr<const CheckpointMeta> meta_;
  std::vector<ImageSize> image_sizes_;
  std::shared_ptr<PolicyNetworkImpl> network_;
};

}  // namespace tandem
