#pragma once
// CPU compute settings for LibTorch and the BLAS beneath it: threads and the allocator.

namespace tandem {

/// Sets LibTorch's intra-op threads to `threads` and, when the BLAS in use is OpenBLAS, its own
/// pool to `blas_threads`: OpenBLAS otherwise keeps a second pool spinning in sched_yield that
/// competes with torch's (measured in docs/benchmarks.md). Returns false when no OpenBLAS was
/// found (the BLAS setting is then left alone). Also calls retain_freed_memory(). Throws
/// ConfigError for a count below 1.
bool set_compute_threads(int threads, int blas_threads = 1);

/// Makes the C library keep freed tensor buffers for reuse instead of handing them back to the
/// kernel after every operation (glibc: mmap threshold 32 MiB, trim threshold 1 GiB, which also
/// stops glibc's threshold from adapting). A steered M = 16 DiT chunk allocates activations of
/// 256 KiB hundreds of times; with glibc's defaults many became fresh mmaps whose page faults
/// were most of the policy benchmark's time (50.8 -> 20.1 ms) and 12-17 % of a steered rollout's
/// (docs/benchmarks.md). The process keeps its peak heap instead. Returns false where the C
/// library is not glibc or refuses (nothing is changed).
bool retain_freed_memory();

}  // namespace tandem
