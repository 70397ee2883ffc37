#include "tandem/policy/row_linear.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cstdint>

#include "tandem/core/error.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#define TANDEM_ROW_LINEAR_KERNEL 1
#endif

namespace tandem {

namespace {

#if defined(TANDEM_ROW_LINEAR_KERNEL)

constexpr std::int64_t kLanes = 8;
constexpr int kRowsPerBlock = 3;  // 3 rows x 4 outputs: 12 accumulators, measured fastest
constexpr int kOutputsPerBlock = 4;

struct Operands {
  const float* x;
  const float* w;
  const float* b;  // nullptr: no bias
  float* y;
  std::int64_t in;
  std::int64_t out;
};

// acc[r][o] += x_r * w_o over the eight lanes at xs[r] and ws[o]
template <int R, int O>
__attribute__((target("avx2,fma"))) inline void step(__m256 (&acc)[R][O],
                                                     const float* const (&xs)[R],
                                                     const float* const (&ws)[O]) {
  __m256 xv[R];
  for (int r = 0; r < R; ++r) xv[r] = _mm256_loadu_ps(xs[r]);
  for (int o = 0; o < O; ++o) {
    const __m256 wv = _mm256_loadu_ps(ws[o]);
    for (int r = 0; r < R; ++r) acc[r][o] = _mm256_fmadd_ps(xv[r], wv, acc[r][o]);
  }
}

// R rows from r0 times O outputs from o0. Every accumulator sees the same k sequence whatever
// R and O are, so a row's bits do not depend on the block it falls in.
template <int R, int O>
__attribute__((target("avx2,fma"))) void block(const Operands& p, std::int64_t r0,
                                               std::int64_t o0) {
  __m256 acc[R][O];
  for (int r = 0; r < R; ++r)
    for (int o = 0; o < O; ++o) acc[r][o] = _mm256_setzero_ps();
  const std::int64_t full = p.in - (p.in % kLanes);
  for (std::int64_t k = 0; k < full; k += kLanes) {
    const float* xs[R];
    const float* ws[O];
    for (int r = 0; r < R; ++r) xs[r] = p.x + ((r0 + r) * p.in) + k;
    for (int o = 0; o < O; ++o) ws[o] = p.w + ((o0 + o) * p.in) + k;
    step<R, O>(acc, xs, ws);
  }
  if (full < p.in) {  // the last lanes from zero-padded copies: no read past a row
    alignas(32) float xt[R][kLanes] = {};
    alignas(32) float wt[O][kLanes] = {};
    const float* xs[R];
    const float* ws[O];
    for (int r = 0; r < R; ++r) {
      for (std::int64_t k = full; k < p.in; ++k) xt[r][k - full] = p.x[((r0 + r) * p.in) + k];
      xs[r] = xt[r];
    }
    for (int o = 0; o < O; ++o) {
      for (std::int64_t k = full; k < p.in; ++k) wt[o][k - full] = p.w[((o0 + o) * p.in) + k];
      ws[o] = wt[o];
    }
    step<R, O>(acc, xs, ws);
  }
  // lanes summed ((0+1)+(2+3)) + ((4+5)+(6+7)) for up to four outputs at once
  const __m256 zero = _mm256_setzero_ps();
  for (int r = 0; r < R; ++r) {
    const __m256 h =
        _mm256_hadd_ps(_mm256_hadd_ps(acc[r][0], O > 1 ? acc[r][1 % O] : zero),
                       _mm256_hadd_ps(O > 2 ? acc[r][2 % O] : zero, O > 3 ? acc[r][3 % O] : zero));
    __m128 sum = _mm_add_ps(_mm256_castps256_ps128(h), _mm256_extractf128_ps(h, 1));
    float* y = p.y + ((r0 + r) * p.out) + o0;
    if constexpr (O == kOutputsPerBlock) {
      if (p.b != nullptr) sum = _mm_add_ps(sum, _mm_loadu_ps(p.b + o0));
      _mm_storeu_ps(y, sum);
    } else {
      alignas(16) float lanes[4];
      _mm_store_ps(lanes, sum);
      for (int o = 0; o < O; ++o) y[o] = p.b != nullptr ? lanes[o] + p.b[o0 + o] : lanes[o];
    }
  }
}

template <int R>
__attribute__((target("avx2,fma"))) void rows(const Operands& p, std::int64_t r0) {
  std::int64_t o = 0;
  for (; o + kOutputsPerBlock <= p.out; o += kOutputsPerBlock) block<R, kOutputsPerBlock>(p, r0, o);
  for (; o < p.out; ++o) block<R, 1>(p, r0, o);
}

void multiply(const Operands& p, std::int64_t n) {
  std::int64_t r = 0;
  for (; r + kRowsPerBlock <= n; r += kRowsPerBlock) rows<kRowsPerBlock>(p, r);
  for (; r < n; ++r) rows<1>(p, r);
}

#endif

}  // namespace

bool row_linear_available() {
#if defined(TANDEM_ROW_LINEAR_KERNEL)
  static const bool available = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return available;
#else
  return false;
#endif
}

torch::Tensor row_linear(const torch::Tensor& x, const torch::Tensor& weight,
                         const torch::Tensor& bias) {
  if (weight.dim() != 2 || x.dim() < 1 || x.size(-1) != weight.size(1) ||
      (bias.defined() && (bias.dim() != 1 || bias.size(0) != weight.size(0)))) {
    throw ConfigError(fmt::format(
        "row_linear: input [..., {}], weight {} and bias {} do not fit (expected [..., in], "
        "[out, in], [out])",
        x.dim() > 0 ? x.size(-1) : 0, fmt::join(weight.sizes(), "x"),
        bias.defined() ? fmt::format("{}", fmt::join(bias.sizes(), "x")) : "none"));
  }
#if defined(TANDEM_ROW_LINEAR_KERNEL)
  const auto cpu_float = [](const torch::Tensor& t) {
    return !t.defined() || (t.device().is_cpu() && t.scalar_type() == torch::kFloat32);
  };
  if (row_linear_available() && !torch::GradMode::is_enabled() && cpu_float(x) &&
      cpu_float(weight) && cpu_float(bias)) {
    const torch::Tensor xc = x.contiguous();
    const torch::Tensor wc = weight.contiguous();
    const torch::Tensor bc = bias.defined() ? bias.contiguous() : bias;
    std::vector<std::int64_t> sizes = x.sizes().vec();
    sizes.back() = weight.size(0);
    torch::Tensor y = torch::empty(sizes, x.options());
    const std::int64_t in = weight.size(1);
    const Operands p{xc.data_ptr<float>(),
                     wc.data_ptr<float>(),
                     bc.defined() ? bc.data_ptr<float>() : nullptr,
                     y.data_ptr<float>(),
                     in,
                     weight.size(0)};
    if (in == 0) {
      y.copy_(bc.defined() ? bc.expand_as(y) : torch::zeros_like(y));
    } else if (y.numel() > 0) {
      multiply(p, xc.numel() / in);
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
