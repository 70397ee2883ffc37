#include "tandem/policy/threads.hpp"

#include <dlfcn.h>
#if defined(__GLIBC__)
#include <malloc.h>
#endif
#include <fmt/format.h>
#include <ATen/Parallel.h>

#include "tandem/core/error.hpp"

namespace tandem {

bool set_compute_threads(int threads, int blas_threads) {
  if (threads < 1 || blas_threads < 1) {
    throw ConfigError(fmt::format("thread counts must be >= 1, got {} (torch) and {} (BLAS)",
                                  threads, blas_threads));
  }
  (void)retain_freed_memory();
  at::set_num_threads(threads);
  // looked up at run time: libtorch reaches OpenBLAS through libblas.so.3, which may be another
  // BLAS
  using SetThreads = void (*)(int);
  auto* set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set == nullptr) return false;
  set(blas_threads);
  return true;
}

bool retain_freed_memory() {
#if defined(__GLIBC__)
  constexpr int kMmapThreshold = 32 << 20;  // glibc's largest on 64-bit
  constexpr int kTrimThreshold = 1 << 30;
  return mallopt(M_MMAP_THRESHOLD, kMmapThreshold) == 1 &&
         mallopt(M_TRIM_THRESHOLD, kTrimThreshold) == 1;
#else
  return false;
#endif
}

}  // namespace tandem
