#pragma once
// The map between a sampler's flattened, normalised particles and action chunks.

#include <functional>
#include <vector>

#include "tandem/data/normalizer.hpp"
#include "tandem/steering/sampler.hpp"

namespace tandem {

/// The network as a sampler sees it: the model output for a batch of noisy normalised chunks at
/// one time (DDIM: the training timestep; flow: t in [0, 1]).
using Denoiser = std::function<ParticleBatch(const ParticleBatch& x, double time)>;

/// Turns rows of T_p x dim normalised values into action chunks in the mask's action space.
struct ChunkCodec {
  Normalizer actions;  ///< per action dimension
  int horizon = 16;    ///< T_p
  ActionMask mask;     ///< which dimensions are deltas
  bool clip = false;   ///< clip normalised values to [-clip_range, clip_range] first
  double clip_range = 1.0;

  /// Values per particle row: T_p x 8.
  [[nodiscard]] int width() const { return horizon * kStateDim; }
  /// True for per-step statistics; throws DataError when the statistics fit neither layout.
  [[nodiscard]] bool per_step() const;
  /// Raw chunks (B x T_p*8, row-major per chunk, mask's action space) normalised.
  [[nodiscard]] Eigen::MatrixXd normalize_rows(const Eigen::MatrixXd& raw) const;
  /// Clips (if enabled) one normalised row in place.
  void clip_row(Eigen::Ref<Eigen::RowVectorXd> row) const;
  /// One particle row (already clipped where needed) as an action chunk.
  [[nodiscard]] ActionChunk decode(const Eigen::Ref<const Eigen::RowVectorXd>& row) const;
  /// Every particle row, clipped (if enabled) and decoded.
  [[nodiscard]] std::vector<ActionChunk> decode_all(const ParticleBatch& x) const;
  /// An action chunk (mask's action space) as a normalised row.
  [[nodiscard]] Eigen::RowVectorXd encode(const ActionChunk& chunk) const;
  /// The training mean of every action (the mean-action baseline), in the mask's action space.
  [[nodiscard]] ActionChunk mean_chunk() const;

 private:
  [[nodiscard]] Eigen::MatrixXd map_rows(const Eigen::MatrixXd& rows, bool forward) const;
};

}  // namespace tandem
