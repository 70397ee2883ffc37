#include "tandem/metrics/path.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

double path_length(const Eigen::MatrixXd& positions) {
  if (positions.cols() != 3) {
    throw DataError(fmt::format("path_length: expected N x 3 positions, got {} x {}",
                                positions.rows(), positions.cols()));
  }
  if (!positions.allFinite()) throw DataError("path_length: the positions contain NaN or Inf");
  double length = 0.0;
  for (Eigen::Index i = 0; i + 1 < positions.rows(); ++i) {
    length += (positions.row(i + 1) - positions.row(i)).norm();
  }
  return length;
}

}  // namespace tandem
