#pragma once
// Checkpoint directories: runs/NAME/step_<n>/ holds config.json, normalization.json,
// dataset.json, state.json, model.pt, ema.pt and optimizer.pt; runs/NAME/latest names the newest
// complete one. A step directory is written under a temporary name and renamed when complete, and
// `latest` is replaced atomically after it, so a crash never leaves a half-written checkpoint.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tandem/data/normalizer.hpp"
#include "tandem/policy/policy_config.hpp"

// declared only: reading a checkpoint's metadata needs no LibTorch, whose headers take ~13 s to
// compile in every translation unit that includes them
namespace torch::nn {
class Module;
}  // namespace torch::nn
namespace torch::optim {
class Optimizer;
}  // namespace torch::optim

namespace tandem {

/// One logged point of the training curve.
struct LossRecord {
  int step = 0;
  double loss = 0.0;
  double valid_loss = -1.0;  ///< -1 when not evaluated at this step
};

/// Everything in a checkpoint besides the weights.
struct CheckpointMeta {
  RunConfig config;
  int state_dim = 0;
  Normalizer states;
  Normalizer actions;
  nlohmann::json dataset;  ///< file, demos, windows, fingerprint
  int step = 0;            ///< optimiser steps taken
  std::vector<LossRecord> history;
};

/// Height and width of one camera's images (pixels).
struct ImageSize {
  int height = 0;
  int width = 0;
  bool operator==(const ImageSize&) const = default;
};

/// The image size of each image key of `meta`'s config, in the config's order, from
/// dataset.json's image_shapes (the size the policy was trained on); throws DataError naming the
/// key when the checkpoint lacks it or holds another shape than [height, width, 3].
[[nodiscard]] std::vector<ImageSize> image_sizes(const CheckpointMeta& meta);

/// The step directory `path` refers to: a step directory itself, or a run directory's `latest`.
/// Throws DataError naming the path when neither holds a checkpoint.
[[nodiscard]] std::filesystem::path resolve_checkpoint(const std::filesystem::path& path);

/// Writes step_<meta.step> under `run_dir` and points `latest` at it; older step directories
/// are removed. `optimizer` may be null.
void write_checkpoint(const std::filesystem::path& run_dir, const CheckpointMeta& meta,
                      torch::nn::Module& model, torch::nn::Module& ema,
                      torch::optim::Optimizer* optimizer);

/// Reads the JSON files of a step directory; throws DataError naming the file and field.
[[nodiscard]] CheckpointMeta read_checkpoint_meta(const std::filesystem::path& step_dir);

/// Loads `file` into `module`, checking that every parameter and buffer exists with the shape the
/// module has; throws DataError naming the file and tensor otherwise (a truncated or foreign file
/// included).
void load_weights(torch::nn::Module& module, const std::filesystem::path& file);

}  // namespace tandem
