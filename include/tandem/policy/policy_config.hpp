#pragma once
// Policy and training settings: YAML presets in configs/, saved as JSON with every checkpoint.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tandem/data/normalizer.hpp"
#include "tandem/data/windows.hpp"
#include "tandem/policy/ddim_sampler.hpp"

namespace tandem {

/// The family of the action generator.
enum class PolicyType {
  kDit,   ///< DiT noise prediction, DDPM training, DDIM sampling
  kFlow,  ///< pi0-style flow matching, Euler sampling
};

/// The per-camera image encoder (VisualEncoder; Diffusion Policy's recipe with a configurable
/// trunk, so that one fitting a 2-core CPU can be chosen: docs/policies.md).
struct VisionConfig {
  int width = 16;                          ///< channels of the first stage (ResNet-18: 64)
  std::vector<int> blocks = {2, 2, 2, 2};  ///< basic blocks per stage (ResNet-18: 2, 2, 2, 2)
  int keypoints = 32;                      ///< spatial-softmax keypoints K
  int features = 64;                       ///< projection width per camera
  int crop_height = 0;  ///< random crop in training, centre crop at inference (0: no crop)
  int crop_width = 0;
};

/// Network sizes.
struct ModelConfig {
  PolicyType type = PolicyType::kDit;
  int hidden = 128;        ///< token width
  int heads = 4;           ///< attention heads (hidden must divide by it)
  int encoder_layers = 2;  ///< transformer layers over observation tokens
  int decoder_layers = 4;  ///< DiT adaLN-zero blocks or flow cross-attention blocks
  int mlp_ratio = 4;       ///< feed-forward width / hidden
  VisionConfig vision;     ///< the camera encoders (unused without image keys)
};

/// Everything that defines a policy's inputs, outputs and sampler.
struct PolicyConfig {
  ModelConfig model;
  WindowSpec window;  ///< observation horizon, T_p, state and image keys, action mask
  NormalizationMode state_normalization = NormalizationMode::kZScore;
  NormalizationMode action_normalization = NormalizationMode::kQuantile;
  /// Action statistics per step of the chunk (T_p x 8) rather than shared by all steps (8).
  bool per_step_action_stats = true;
  DdimConfig diffusion;      ///< DiT: schedule and DDIM steps
  bool clip_sample = true;   ///< DiT: clip x^ to [-1, 1] in normalised space
  int flow_steps = 10;       ///< flow: Euler steps
  double flow_beta_a = 1.5;  ///< flow: training time t ~ Beta(a, b) * 0.999 + 0.001
  double flow_beta_b = 1.0;
  /// openpi observation keys -> policy inputs, for `tandem serve` (e.g. "observation/state" ->
  /// "state", "observation/image" -> "scene_image").
  std::map<std::string, std::string> serve_keys;
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// Optimisation settings.
struct TrainConfig {
  int steps = 2000;
  int batch_size = 64;
  int grad_accumulation = 1;
  double lr = 3e-4;
  double weight_decay = 1e-6;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double adam_eps = 1e-8;
  std::string lr_schedule = "constant";  ///< "constant" or "cosine" (warmup, then to final_lr)
  int warmup_steps = 0;
  int decay_steps = 0;  ///< cosine: steps from peak to final_lr (0: the whole run)
  double final_lr = 0.0;
  std::string ema = "power";  ///< "power" (decay 1 - (1 + step)^-ema_power) or "fixed"
  double ema_power = 0.75;
  double ema_decay = 0.9999;  ///< power: upper bound; fixed: the decay
  double grad_clip = 1.0;     ///< max gradient norm (0 = off)
  std::uint64_t seed = 42;
  int threads = 1;  ///< torch intra-op threads (1 was fastest on 2 cores)
  /// Camera frames stay in the dataset file behind a cache of this many MiB (0: all in memory).
  int image_cache_mb = 512;
  int log_every = 50;
  int valid_every = 500;
  int checkpoint_every = 1000;
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// A training run: the policy and how to train it.
struct RunConfig {
  std::string name = "policy";
  PolicyConfig policy;
  TrainConfig train;
};

/// Reads a YAML or JSON file into JSON; throws ConfigError naming the file and line on bad syntax.
[[nodiscard]] nlohmann::json read_config_file(const std::filesystem::path& path);
/// Sets `dotted.path=value` in `config` (the value parsed as a YAML scalar or list); throws
/// ConfigError for a malformed override.
void apply_override(nlohmann::json& config, const std::string& assignment);
/// The run config from JSON; throws ConfigError naming any unknown or mistyped field.
[[nodiscard]] RunConfig run_config_from_json(const nlohmann::json& j);
/// The complete config as JSON (every field, defaults included).
[[nodiscard]] nlohmann::json to_json(const RunConfig& config);
/// Parses "dit" / "flow".
[[nodiscard]] PolicyType parse_policy_type(const std::string& text);

}  // namespace tandem
