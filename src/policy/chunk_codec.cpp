#include "tandem/policy/chunk_codec.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

void ChunkCodec::clip_row(Eigen::Ref<Eigen::RowVectorXd> row) const {
  if (clip) row = row.cwiseMax(-clip_range).cwiseMin(clip_range);
}

ActionChunk ChunkCodec::decode(const Eigen::Ref<const Eigen::RowVectorXd>& row) const {
  const int dims = actions.dims();
  if (dims != kStateDim || row.size() != width()) {
    throw DataError(fmt::format("chunk codec: expected {} x {} values, got {} (action dims {})",
                                horizon, kStateDim, row.size(), dims));
  }
  const Eigen::MatrixXd normalized =
      Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          row.data(), horizon, dims);
  return actions.unnormalize(normalized);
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
  const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> normalized =
      actions.normalize(chunk);
  return Eigen::Map<const Eigen::RowVectorXd>(normalized.data(), normalized.size());
}

}  // namespace tandem
