#pragma once
// CPU thread settings for LibTorch and the BLAS beneath it.

namespace tandem {

/// Sets LibTorch's intra-op threads to `threads` and, when the BLAS in use is OpenBLAS, its own
/// pool to `blas_threads`: OpenBLAS otherwise keeps a second pool spinning in sched_yield that
/// competes with torch's (measured in docs/benchmarks.md). Returns false when no OpenBLAS was
/// found (the BLAS setting is then left alone). Throws ConfigError for a count below 1.
bool set_compute_threads(int threads, int blas_threads = 1);

}  // namespace tandem
