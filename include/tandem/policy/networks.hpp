#pragma once
// The policy networks (SPEC §7): an observation encoder shared by both families, a DiT decoder of
// adaLN-zero blocks (noise prediction) and a pi0-style flow decoder (velocity prediction).

#include <torch/torch.h>

#include <vector>

#include "tandem/policy/policy.hpp"
#include "tandem/policy/policy_config.hpp"

namespace tandem {

/// A batch of normalised observations.
struct ObservationTensors {
  torch::Tensor states;  ///< [B, H, state_dim] float
  std::vector<torch::Tensor>
      images;  ///< per camera: [B, H, 3, h, w] float in [-1, 1] (2 x / 255 - 1)
};

/// softmax(q_h k_h^T / sqrt(d)) v_h for each head h (the h-th block of d = E / heads columns) of
/// contiguous float CPU tensors q [B, L, E], k and v [B, S, E]: what Attention computes without
/// autograd, in one pass instead of LibTorch 1.13's per-matrix BLAS calls (a 16 x 16 x 16
/// product per particle and head; docs/benchmarks.md).
[[nodiscard]] torch::Tensor attend_cpu(const torch::Tensor& q, const torch::Tensor& k,
                                       const torch::Tensor& v, int heads);

/// Multi-head attention of queries x over keys/values `memory`, batch first; without autograd
/// on the CPU it runs attend_cpu.
class AttentionImpl : public torch::nn::Module {
 public:
  AttentionImpl(int hidden, int heads);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& memory);

 private:
  torch::Tensor attend(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v);
  int heads_;
  torch::nn::Linear q_{nullptr}, k_{nullptr}, v_{nullptr}, out_{nullptr};
};
TORCH_MODULE(Attention);

/// Crops `images` [N, 3, h, w] to [N, 3, height, width]: with `random`, each image at its own
/// offset floor((h - height) U), U ~ U[0, 1) from torch's generator (Diffusion Policy's
/// CropRandomizer in training); otherwise all at the centre, offset round-half-even((h - height) /
/// 2) as torchvision's CenterCrop. Throws DataError when the crop is larger than the images.
[[nodiscard]] torch::Tensor crop_images(const torch::Tensor& images, int height, int width,
                                        bool random);

/// One camera's encoder after Diffusion Policy's image recipe (docs/policies.md): a ResNet trunk
/// (7x7 stem and max-pool, basic blocks, widths w, 2w, 4w, 8w) with GroupNorm of 16 channels per
/// group in place of BatchNorm, a spatial-softmax keypoint head (1x1 convolution to K maps,
/// softmax over each map, expected (x, y) on a [-1, 1] grid) and Linear + ReLU to `features`.
/// Width 64 with blocks 2, 2, 2, 2 is ResNet-18. Images are cropped first: at random in training
/// mode, at the centre otherwise.
class VisualEncoderImpl : public torch::nn::Module {
 public:
  explicit VisualEncoderImpl(const VisionConfig& config);
  /// [N, features] for images [N, 3, h, w] scaled to [-1, 1].
  torch::Tensor forward(const torch::Tensor& images);
  /// The keypoints (x0, y0, x1, y1, ...) [N, 2K] before the projection.
  torch::Tensor keypoints(const torch::Tensor& images);

 private:
  struct Block {
    torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, downsample{nullptr};
    torch::nn::GroupNorm norm1{nullptr}, norm2{nullptr}, downsample_norm{nullptr};
  };
  VisionConfig config_;
  torch::nn::Conv2d stem_{nullptr};
  torch::nn::GroupNorm stem_norm_{nullptr};
  std::vector<Block> blocks_;
  torch::nn::Conv2d keypoint_maps_{nullptr};
  torch::nn::Linear projection_{nullptr};
};
TORCH_MODULE(VisualEncoder);

/// Observation tokens (one state token and one token per camera for each of the H frames)
/// through a pre-LN transformer encoder. Each camera has its own VisualEncoder.
class ObservationEncoderImpl : public torch::nn::Module {
 public:
  ObservationEncoderImpl(const PolicyConfig& config, int state_dim);
  /// [B, tokens, hidden].
  torch::Tensor forward(const ObservationTensors& obs);

 private:
  struct Layer {
    torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr};
    Attention attention{nullptr};
    torch::nn::Sequential mlp{nullptr};
  };
  torch::nn::Sequential state_mlp_{nullptr};
  std::vector<VisualEncoder> cameras_;
  std::vector<torch::nn::Linear> camera_tokens_;
  torch::Tensor position_;
  std::vector<Layer> layers_;
  torch::nn::LayerNorm final_norm_{nullptr};
};
TORCH_MODULE(ObservationEncoder);

/// Encoder plus the family's decoder: forward(x_t, time, memory) is epsilon (DiT, time = training
/// timestep) or velocity (flow, time in [0, 1]) for x_t of shape [B, T_p, action_dim].
class PolicyNetworkImpl : public torch::nn::Module {
 public:
  PolicyNetworkImpl(const PolicyConfig& config, int state_dim);
  /// The observation memory, [B, tokens, hidden].
  torch::Tensor encode(const ObservationTensors& obs);
  /// Model output [B, T_p, action_dim]; `memory` may have batch 1 (broadcast to B). Without
  /// autograd every product is row_linear's, so a row's output does not depend on the other rows.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& time,
                        const torch::Tensor& memory);

 private:
  struct Block {
    torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr}, norm3{nullptr};
    Attention self_attention{nullptr}, cross_attention{nullptr};
    torch::nn::Sequential mlp{nullptr};
    torch::nn::Linear modulation{nullptr};  // DiT: adaLN-zero shift/scale/gate x 2
  };
  torch::Tensor time_embedding(const torch::Tensor& time) const;

  PolicyConfig config_;
  ObservationEncoder encoder_{nullptr};
  torch::nn::Linear action_in_{nullptr};
  torch::nn::Sequential time_mlp_{nullptr};
  torch::Tensor action_position_;
  std::vector<Block> blocks_;
  torch::nn::LayerNorm final_norm_{nullptr};
  torch::nn::Linear final_modulation_{nullptr};
  torch::nn::Linear action_out_{nullptr};
};
TORCH_MODULE(PolicyNetwork);

}  // namespace tandem
