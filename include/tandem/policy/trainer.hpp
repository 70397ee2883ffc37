#pragma once
// Training a policy from windows (SPEC §7): AdamW, EMA, gradient clipping, seeded and resumable.

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <vector>

#include "tandem/data/windows.hpp"
#include "tandem/policy/checkpoint.hpp"
#include "tandem/policy/networks.hpp"
#include "tandem/policy/policy.hpp"

namespace tandem {

class ProcessGroup;

/// The windows a run trains and validates on, and what identifies the data.
struct TrainingData {
  WindowSet train;
  WindowSet valid;
  nlohmann::json dataset;  ///< file, demos, windows, fingerprint: saved with the checkpoint
};

/// Cuts the /mask/train and /mask/valid demos of `file` into windows for `config`, first
/// resolving its state-key patterns against the dataset (written back into `config`). Throws
/// DataError naming the file, demo and key when the data does not fit the config. With
/// `max_demos` > 0 only the file's first max_demos demos count (a data budget: with tandem
/// record's per-episode seeds, the first N demos of a recording are an N-demo recording).
/// Camera frames stay in the file behind caches of `image_cache_bytes` (training) and a quarter
/// of it (validation); 0 loads them into memory.
[[nodiscard]] TrainingData load_training_data(const std::filesystem::path& file,
                                              PolicyConfig& config, int max_demos = 0,
                                              std::size_t image_cache_bytes = 0);

/// What the trainer reports every train.log_every steps.
struct TrainProgress {
  int step = 0;
  int steps = 0;
  double loss = 0.0;         ///< mean training loss since the last report
  double valid_loss = -1.0;  ///< EMA validation loss when evaluated at this step, else -1
  double samples_per_s = 0.0;
  double eta_s = 0.0;
};

/// Trains one policy. Every step draws its batch and noise from a generator seeded with
/// (train.seed, step), so a resumed run continues the uninterrupted run's loss curve exactly.
/// Data-parallel: every rank draws the whole batch's windows and noise from that generator and
/// trains on its share; gradients are averaged, so N ranks follow one rank's loss curve.
class Trainer {
 public:
  /// Fits the normalisation statistics on `train`; throws DataError when the windows do not fit
  /// the config (state or image keys) and ConfigError for invalid settings.
  Trainer(RunConfig config, WindowSet train, WindowSet valid, nlohmann::json dataset);
  /// Continues from a checkpoint of the same architecture trained on the same data; throws
  /// DataError naming the mismatch otherwise.
  void resume(const std::filesystem::path& checkpoint);
  /// Trains as one rank of `group` from now on: train.batch_size stays the global batch (it must
  /// divide by the ranks; ConfigError otherwise) and only rank 0 validates, reports progress and
  /// writes checkpoints.
  void set_process_group(std::shared_ptr<ProcessGroup> group);
  /// Trains until train.steps, writing checkpoints into `run_dir` every train.checkpoint_every
  /// steps and at the end. Returns the whole loss history.
  std::vector<LossRecord> run(const std::filesystem::path& run_dir,
                              const std::function<void(const TrainProgress&)>& progress = {});
  /// Mean loss of the EMA network on (up to 512) validation windows with fixed noise; -1 without
  /// validation windows.
  [[nodiscard]] double validation_loss();
  /// The policy the EMA weights define now.
  [[nodiscard]] Policy policy() const;
  /// Optimiser steps taken.
  [[nodiscard]] int step() const { return meta_.step; }

 private:
  /// The noise and diffusion/flow time of `count` training samples.
  struct NoiseDraw {
    torch::Tensor noise;  ///< [count, T_p, 8]
    torch::Tensor time;   ///< DiT: int64 step in 0..train_steps-1; flow: t in (0.001, 1)
  };
  [[nodiscard]] NoiseDraw draw_noise(std::int64_t count) const;
  /// The windows of micro-batch `micro` of step `step`, from a generator of their own so that
  /// the next step's can be read ahead.
  [[nodiscard]] torch::Tensor batch_indices(int step, int micro) const;
  torch::Tensor batch_loss(PolicyNetwork& network, const WindowSet& set,
                           const torch::Tensor& indices, const NoiseDraw& draw);
  void update_ema();
  [[nodiscard]] double learning_rate(int step) const;

  CheckpointMeta meta_;
  WindowSet train_, valid_;
  PolicyNetwork model_{nullptr}, ema_{nullptr};
  std::unique_ptr<torch::optim::AdamW> optimizer_;
  std::vector<double> alphas_cumprod_;
  std::shared_ptr<ProcessGroup> group_;
};

}  // namespace tandem
