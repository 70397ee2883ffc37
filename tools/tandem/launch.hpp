#pragma once
// `--nproc N`: runs this very command as N local ranks of a data-parallel job (torchrun's
// standalone mode in miniature).

#include <string>

namespace tandem::cli {

/// Re-runs the current command line without `option` (and its value) as `ranks` child processes
/// with RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR=127.0.0.1 and a free MASTER_PORT set, and waits
/// for all of them. When one fails the others are stopped and Error names the rank that failed
/// first and how.
void launch_local_ranks(int ranks, const std::string& option);

}  // namespace tandem::cli
