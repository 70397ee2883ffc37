#include "tandem/policy/row_linear.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <unordered_map>

#include "tandem/core/error.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#define TANDEM_ROW_LINEAR_KERNEL 1
#endif

namespace tandem {

namespace {

#if defined(TANDEM_ROW_LINEAR_KERNEL)

// Both kernels hold outputs in the lanes of their registers and step k from 0 to in - 1 with one
// fused multiply-add per output, from the weight transposed to [in, stride] (stride: the outputs
// rounded up to 16, zeros past them). An output's sum is so the same whatever the register width,
// the row's place in a block and the other rows.
constexpr std::int64_t kStrideMultiple = 16;

struct Operands {
  const float* x;   // [rows, in]
  const float* wt;  // [in, stride]
  const float* b;   // [out], nullptr: no bias
  float* y;         // [rows, out]
  std::int64_t in;
  std::int64_t out;
  std::int64_t stride;
};

namespace avx512 {

constexpr std::int64_t kLanes = 16;

// R rows from r0 times V registers of outputs from o0 (the last one possibly partial)
template <int R, int V>
__attribute__((target("avx512f"))) void block(const Operands& p, std::int64_t r0, std::int64_t o0) {
  __m512 acc[R][V];
  for (int r = 0; r < R; ++r)
    for (int v = 0; v < V; ++v) acc[r][v] = _mm512_setzero_ps();
  const float* x = p.x + (r0 * p.in);
  for (std::int64_t k = 0; k < p.in; ++k) {
    __m512 w[V];
    for (int v = 0; v < V; ++v) w[v] = _mm512_loadu_ps(p.wt + (k * p.stride) + o0 + (v * kLanes));
    for (int r = 0; r < R; ++r) {
      const __m512 xk = _mm512_set1_ps(x[(r * p.in) + k]);
      for (int v = 0; v < V; ++v) acc[r][v] = _mm512_fmadd_ps(xk, w[v], acc[r][v]);
    }
  }
  for (int v = 0; v < V; ++v) {
    const std::int64_t o = o0 + (v * kLanes);
    const std::int64_t valid = p.out - o < kLanes ? p.out - o : kLanes;
    const auto mask = static_cast<__mmask16>((1U << valid) - 1U);
    const __m512 bias = p.b != nullptr ? _mm512_maskz_loadu_ps(mask, p.b + o) : _mm512_setzero_ps();
    for (int r = 0; r < R; ++r) {
      const __m512 y = p.b != nullptr ? _mm512_add_ps(acc[r][v], bias) : acc[r][v];
      _mm512_mask_storeu_ps(p.y + ((r0 + r) * p.out) + o, mask, y);
    }
  }
}

template <int R>
__attribute__((target("avx512f"))) void rows(const Operands& p, std::int64_t r0) {
  std::int64_t o = 0;
  for (; o + (2 * kLanes) <= p.out; o += 2 * kLanes) block<R, 2>(p, r0, o);
  for (; o < p.out; o += kLanes) block<R, 1>(p, r0, o);
}

__attribute__((target("avx512f"))) void multiply(const Operands& p, std::int64_t n) {
  std::int64_t r = 0;
  for (; r + 8 <= n; r += 8) rows<8>(p, r);  // 8 rows x 32 outputs: 16 accumulators, fastest
  if (r + 4 <= n) rows<4>(p, r), r += 4;
  if (r + 2 <= n) rows<2>(p, r), r += 2;
  if (r < n) rows<1>(p, r);
}

}  // namespace avx512

namespace avx2 {

constexpr std::int64_t kLanes = 8;

__attribute__((target("avx2"))) __m256i lane_mask(std::int64_t valid) {
  const __m256i index = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(valid)), index);
}

template <int R, int V>
__attribute__((target("avx2,fma"))) void block(const Operands& p, std::int64_t r0,
                                               std::int64_t o0) {
  __m256 acc[R][V];
  for (int r = 0; r < R; ++r)
    for (int v = 0; v < V; ++v) acc[r][v] = _mm256_setzero_ps();
  const float* x = p.x + (r0 * p.in);
  for (std::int64_t k = 0; k < p.in; ++k) {
    __m256 w[V];
    for (int v = 0; v < V; ++v) w[v] = _mm256_loadu_ps(p.wt + (k * p.stride) + o0 + (v * kLanes));
    for (int r = 0; r < R; ++r) {
      const __m256 xk = _mm256_broadcast_ss(x + (r * p.in) + k);
      for (int v = 0; v < V; ++v) acc[r][v] = _mm256_fmadd_ps(xk, w[v], acc[r][v]);
    }
  }
  for (int v = 0; v < V; ++v) {
    const std::int64_t o = o0 + (v * kLanes);
    const std::int64_t valid = p.out - o < kLanes ? p.out - o : kLanes;
    const __m256i mask = lane_mask(valid);
    const __m256 bias = p.b != nullptr ? _mm256_maskload_ps(p.b + o, mask) : _mm256_setzero_ps();
    for (int r = 0; r < R; ++r) {
      const __m256 y = p.b != nullptr ? _mm256_add_ps(acc[r][v], bias) : acc[r][v];
      _mm256_maskstore_ps(p.y + ((r0 + r) * p.out) + o, mask, y);
    }
  }
}

template <int R>
__attribute__((target("avx2,fma"))) void rows(const Operands& p, std::int64_t r0) {
  std::int64_t o = 0;
  for (; o + (2 * kLanes) <= p.out; o += 2 * kLanes) block<R, 2>(p, r0, o);
  for (; o < p.out; o += kLanes) block<R, 1>(p, r0, o);
}

__attribute__((target("avx2,fma"))) void multiply(const Operands& p, std::int64_t n) {
  std::int64_t r = 0;
  for (; r + 4 <= n; r += 4) rows<4>(p, r);  // 4 rows x 16 outputs: 8 accumulators, fastest
  if (r + 2 <= n) rows<2>(p, r), r += 2;
  if (r < n) rows<1>(p, r);
}

}  // namespace avx2

// A weight transposed for the kernels, kept while its tensor lives and is unchanged: a served
// policy's weights are packed once, not in every product.
struct PackedWeight {
  explicit PackedWeight(const torch::Tensor& weight)
      : owner(weight.getIntrusivePtr()), storage(weight.storage().getWeakStorageImpl()) {}

  // held weakly, which keeps their addresses from being reused while this entry exists
  c10::weak_intrusive_ptr<c10::TensorImpl, c10::UndefinedTensorImpl> owner;
  c10::weak_intrusive_ptr<c10::StorageImpl> storage;
  std::int64_t version = 0;
  const void* data = nullptr;
  std::int64_t in = 0;
  std::int64_t out = 0;
  std::int64_t stride = 0;
  std::vector<float> transposed;  // [in, stride]
};

PackedWeight pack(const torch::Tensor& weight) {
  PackedWeight p(weight);
  p.data = weight.data_ptr();
  p.version = weight.is_inference() ? 0 : weight._version();
  const torch::Tensor w = weight.contiguous();
  p.out = w.size(0);
  p.in = w.size(1);
  p.stride = (p.out + kStrideMultiple - 1) / kStrideMultiple * kStrideMultiple;
  p.transposed.assign(static_cast<std::size_t>(p.in * p.stride), 0.0F);
  const float* source = w.data_ptr<float>();
  for (std::int64_t o = 0; o < p.out; ++o) {
    for (std::int64_t k = 0; k < p.in; ++k)
      p.transposed[static_cast<std::size_t>((k * p.stride) + o)] = source[(o * p.in) + k];
  }
  return p;
}

// Weights packed once (row_linear_pack), by tensor, shared by every thread. A new version (an
// in-place change LibTorch counts) or new storage (set_data) repacks a weight; entries of tensors
// gone are dropped by the next row_linear_pack. Other weights are packed for each product.
class PackedWeights {
 public:
  void add(const torch::Tensor& weight) {
    if (weight.is_inference()) return;  // no version counter to see changes by
    auto packed = std::make_shared<const PackedWeight>(pack(weight));
    const std::unique_lock lock(mutex_);
    std::erase_if(packed_, [](const auto& entry) { return entry.second->owner.expired(); });
    packed_[weight.unsafeGetTensorImpl()] = std::move(packed);
  }

  std::shared_ptr<const PackedWeight> get(const torch::Tensor& weight) {
    if (weight.is_inference()) return std::make_shared<const PackedWeight>(pack(weight));
    const c10::TensorImpl* key = weight.unsafeGetTensorImpl();
    {
      const std::shared_lock lock(mutex_);
      const auto it = packed_.find(key);
      if (it == packed_.end()) return std::make_shared<const PackedWeight>(pack(weight));
      if (fresh(*it->second, weight)) return it->second;
    }
    auto packed = std::make_shared<const PackedWeight>(pack(weight));
    const std::unique_lock lock(mutex_);
    packed_[key] = packed;
    return packed;
  }

 private:
  static bool fresh(const PackedWeight& p, const torch::Tensor& weight) {
    return !p.owner.expired() && !p.storage.expired() &&
           p.storage._unsafe_get_target() == weight.storage().unsafeGetStorageImpl() &&
           p.version == weight._version() && p.data == weight.data_ptr() &&
           p.out == weight.size(0) && p.in == weight.size(1);
  }

  std::shared_mutex mutex_;
  std::unordered_map<const c10::TensorImpl*, std::shared_ptr<const PackedWeight>> packed_;
};

// what the kernels read: an undefined tensor (no bias) or a CPU float32 one
bool cpu_float(const torch::Tensor& t) {
  return !t.defined() || (t.device().is_cpu() && t.scalar_type() == torch::kFloat32);
}

PackedWeights& packed_weights() {
  static PackedWeights weights;
  return weights;
}

#endif

}  // namespace

void row_linear_pack(const torch::nn::Module& module) {
#if defined(TANDEM_ROW_LINEAR_KERNEL)
  if (row_linear_kernels().empty()) return;
  for (const auto& child : module.modules()) {
    const auto* linear = child->as<torch::nn::Linear>();
    if (linear != nullptr && cpu_float(linear->weight)) packed_weights().add(linear->weight);
  }
#else
  (void)module;
#endif
}

bool row_linear_available() { return !row_linear_kernels().empty(); }

const std::vector<std::string>& row_linear_kernels() {
#if defined(TANDEM_ROW_LINEAR_KERNEL)
  static const std::vector<std::string> kernels = [] {
    std::vector<std::string> k;
    if (__builtin_cpu_supports("avx512f")) k.emplace_back("avx512");
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) k.emplace_back("avx2");
    return k;
  }();
#else
  static const std::vector<std::string> kernels;
#endif
  return kernels;
}

torch::Tensor row_linear(const torch::Tensor& x, const torch::Tensor& weight,
                         const torch::Tensor& bias, std::string_view kernel) {
  if (weight.dim() != 2 || x.dim() < 1 || x.size(-1) != weight.size(1) ||
      (bias.defined() && (bias.dim() != 1 || bias.size(0) != weight.size(0)))) {
    throw ConfigError(fmt::format(
        "row_linear: input [..., {}], weight {} and bias {} do not fit (expected [..., in], "
        "[out, in], [out])",
        x.dim() > 0 ? x.size(-1) : 0, fmt::join(weight.sizes(), "x"),
        bias.defined() ? fmt::format("{}", fmt::join(bias.sizes(), "x")) : "none"));
  }
  const std::vector<std::string>& kernels = row_linear_kernels();
  if (!kernel.empty() && std::find(kernels.begin(), kernels.end(), kernel) == kernels.end()) {
    throw ConfigError(fmt::format("row_linear: no kernel \"{}\" on this CPU (it has: {})", kernel,
                                  fmt::join(kernels, ", ")));
  }
#if defined(TANDEM_ROW_LINEAR_KERNEL)
  if (!kernels.empty() && !torch::GradMode::is_enabled() && cpu_float(x) && cpu_float(weight) &&
      cpu_float(bias)) {
    const bool wide = kernel.empty() ? kernels.front() == "avx512" : kernel == "avx512";
    const torch::Tensor xc = x.contiguous();
    const torch::Tensor bc = bias.defined() ? bias.contiguous() : bias;
    std::vector<std::int64_t> sizes = x.sizes().vec();
    sizes.back() = weight.size(0);
    torch::Tensor y = torch::empty(sizes, x.options());
    if (weight.size(1) == 0) {  // the empty sum, +0, plus the bias
      y.zero_();
      if (bc.defined()) y.add_(bc);
    } else if (y.numel() > 0) {
      const std::shared_ptr<const PackedWeight> w = packed_weights().get(weight);
      const Operands p{xc.data_ptr<float>(),
                       w->transposed.data(),
                       bc.defined() ? bc.data_ptr<float>() : nullptr,
                       y.data_ptr<float>(),
                       w->in,
                       w->out,
                       w->stride};
      const std::int64_t rows = xc.numel() / w->in;
      if (wide) {
        avx512::multiply(p, rows);
      } else {
        avx2::multiply(p, rows);
      }
    }
    return y;
  }
#endif
  return torch::linear(x, weight, bias);
}

torch::Tensor row_linear(const torch::Tensor& x, const torch::nn::Linear& linear) {
  return row_linear(x, linear->weight, linear->bias);
}

}  // namespace tandem
