#pragma once
// A linear layer whose every output row depends on its input row alone, bit for bit: the same
// row gives the same bits whether it is multiplied alone or among any other rows, and on any
// x86-64 CPU with AVX2 and FMA. BLAS does not promise this (OpenBLAS's sgemm picks kernels, and so
// rounding, by the row count and a row's place in its tile), so replies of batched serving would
// otherwise differ from one-at-a-time serving in the last float bits. Also faster than LibTorch's
// linear for a served request's products (no dispatch, weights packed once):
// docs/benchmarks.md "Packed products on AVX-512".

#include <torch/torch.h>

#include <string>
#include <string_view>
#include <vector>

namespace tandem {

/// True when row_linear runs its own kernel on this CPU (x86-64 with AVX2 and FMA).
[[nodiscard]] bool row_linear_available();

/// row_linear's kernels on this CPU, fastest first: "avx512" (AVX-512F), "avx2" (AVX2 and FMA);
/// empty where it is LibTorch's linear. All give the same bits.
[[nodiscard]] const std::vector<std::string>& row_linear_kernels();

/// Packs the weights of `module`'s linear layers for row_linear once, so that products with them
/// skip the packing row_linear otherwise does in every call: a transposed copy of each weight
/// (about the weights' memory again), shared by all threads, released by the next call of this
/// function after its tensor is gone. An in-place change LibTorch counts (mul_, copy_, ...) or
/// new storage (set_data) repacks a weight; a change through .data() (as LibTorch's optimisers
/// make) is not seen: pack weights that no longer change, as a Policy's.
void row_linear_pack(const torch::nn::Module& module);

/// x W^T + b over x's last dimension ([..., in] -> [..., out]) with each output element one
/// float32 fused multiply-add per input in order (s = 0; s = fma(x_k, w_k, s) for k = 0 .. in - 1)
/// plus b[o], from the weight transposed (packed by row_linear_pack, else in this call).
/// `kernel` names one of row_linear_kernels() (for tests and benchmarks; empty: the fastest;
/// ignored where LibTorch's linear runs).
/// Where no kernel applies (gradients wanted, not a CPU float32 tensor, a CPU without AVX2 and
/// FMA) it is torch::linear, which rounds by row count. Throws ConfigError for shapes that do not
/// fit or a kernel this CPU lacks.
[[nodiscard]] torch::Tensor row_linear(const torch::Tensor& x, const torch::Tensor& weight,
                                       const torch::Tensor& bias, std::string_view kernel = {});

/// row_linear with a LibTorch module's parameters.
[[nodiscard]] torch::Tensor row_linear(const torch::Tensor& x, const torch::nn::Linear& linear);

}  // namespace tandem
