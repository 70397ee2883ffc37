#include "tandem/policy/threads.hpp"

#include <dlfcn.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include "tandem/core/error.hpp"

namespace tandem {

bool set_compute_threads(int threads, int blas_threads) {
  if (threads < 1 || blas_threads < 1) {
    throw ConfigError(fmt::format("thread counts must be >= 1, got {} (torch) and {} (BLAS)",
                                  threads, blas_threads));
  }
  torch::set_num_threads(threads);
  // looked up at run time: libtorch reaches OpenBLAS through libblas.so.3, which may be another
  // BLAS
  using SetThreads = void (*)(int);
  auto* set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (set == nullptr) return false;
  set(blas_threads);
  return true;
}

}  // namespace tandem
