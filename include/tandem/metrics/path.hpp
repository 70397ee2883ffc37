#pragma once
// Path length and waiting drift of an end-effector trajectory (SPEC §8).

#include <Eigen/Core>

namespace tandem {

/// sum_i ||x_{i+1} - x_i|| over N x 3 positions (0 for fewer than 2). Waiting drift is this
/// over an idle trial. Throws DataError when positions are not N x 3 or not finite.
[[nodiscard]] double path_length(const Eigen::MatrixXd& positions);

}  // namespace tandem
