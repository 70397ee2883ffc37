#include "tandem/policy/chunk_codec.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

}  // namespace

bool ChunkCodec::per_step() const {
  if (actions.dims() == width()) return true;
  if (actions.dims() == kStateDim) return false;
  throw DataError(
      fmt::format("chunk codec: action statistics have {} dimensions, expected {} "
                  "(shared) or T_p x {} = {} (per step)",
                  actions.dims(), kStateDim, kStateDim, width()));
}

Eigen::MatrixXd ChunkCodec::map_rows(const Eigen::MatrixXd& rows, bool forward) const {
  if (rows.cols() != width()) {
    throw DataError(fmt::format("chunk codec: expected rows of {} x {} = {} values, got {}",
                                horizon, kStateDim, width(), rows.cols()));
  }
  if (per_step()) return forward ? actions.normalize(rows) : actions.unnormalize(rows);
  // shared statistics: every action of every chunk is one sample of the 8 dimensions
  const RowMajor flat = rows;
  const Eigen::Map<const RowMajor> steps(flat.data(), flat.rows() * horizon, kStateDim);
  const RowMajor mapped = forward ? actions.normalize(steps) : actions.unnormalize(steps);
  return Eigen::Map<const RowMajor>(mapped.data(), rows.rows(), width());
}

Eigen::MatrixXd ChunkCodec::normalize_rows(const Eigen::MatrixXd& raw) const {
  return map_rows(raw, true);
}

void ChunkCodec::clip_row(Eigen::Ref<Eigen::RowVectorXd> row) const {
  if (clip) row = row.cwiseMax(-clip_range).cwiseMin(clip_range);
}

ActionChunk ChunkCodec::decode(const Eigen::Ref<const Eigen::RowVectorXd>& row) const {
  const RowMajor raw = map_rows(Eigen::MatrixXd(row), false);
  return Eigen::Map<const RowMajor>(raw.data(), horizon, kStateDim);
}

std::vector<ActionChunk> ChunkCodec::decode_all(const ParticleBatch& x) const {
  std::vector<ActionChunk> chunks;
  chunks.reserve(static_cast<std::size_t>(x.rows()));
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    Eigen::RowVectorXd row = x.row(r);
    clip_row(row);
    chunks.push_back(decode(row));
  }
  return chunks;
}

Eigen::RowVectorXd ChunkCodec::encode(const ActionChunk& chunk) const {
  if (chunk.rows() != horizon) {
    throw DataError(
        fmt::format("chunk codec: expected a chunk of {} actions, got {}", horizon, chunk.rows()));
  }
  const Eigen::Map<const Eigen::RowVectorXd> flat(chunk.data(), chunk.size());
  return map_rows(Eigen::MatrixXd(flat), true);
}

ActionChunk ChunkCodec::mean_chunk() const {
  if (per_step()) return Eigen::Map<const RowMajor>(actions.mean().data(), horizon, kStateDim);
  return actions.mean().transpose().replicate(horizon, 1);
}

}  // namespace tandem
