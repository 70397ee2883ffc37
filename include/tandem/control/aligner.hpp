#pragma once
// Chunk alignment for sped-up execution (paper Eq. 3, SPEC §3).

#include <Eigen/Core>

#include "tandem/core/action.hpp"

namespace tandem {

/// Eq. 3: t_s* = argmin_{t_s in 1..k} ||pos(a[t_s]) - pos(a_prev)||, 1-based, ties to the smallest
/// t_s. `absolute_chunk` holds absolute targets; k is capped at the chunk length. Rows whose
/// position is not finite never win; when none is finite the result is 1.
[[nodiscard]] int align_chunk(const ActionChunk& absolute_chunk,
                              const Eigen::Vector3d& previous_position, int max_truncation);

}  // namespace tandem
