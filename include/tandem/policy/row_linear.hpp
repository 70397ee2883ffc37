#pragma once
// A linear layer whose every output row depends on its input row alone, bit for bit: the same
// row gives the same bits whether it is multiplied alone or among any other rows. BLAS does not
// promise this (OpenBLAS's sgemm picks kernels, and so rounding, by the row count and a row's
// place in its tile), so replies of batched serving would otherwise differ from one-at-a-time
// serving in the last float bits. Also faster than LibTorch's linear for the few rows of a
// served request (no packing, no dispatch): docs/benchmarks.md "Row-stable products".

#include <torch/torch.h>

namespace tandem {

/// True when row_linear runs its own kernel on this CPU (x86-64 with AVX2 and FMA).
[[nodiscard]] bool row_linear_available();

/// x W^T + b over x's last dimension ([..., in] -> [..., out]) with each output element the
/// same fixed sequence of float32 fused multiply-adds over the input: eight lanes over
/// k = l, l + 8, ... (a zero-padded last step), summed ((0+1)+(2+3)) + ((4+5)+(6+7)), plus
/// b[o]. Where the kernel does not apply (gradients wanted, not a CPU float32 tensor, a CPU
/// without AVX2 and FMA) it is torch::linear, which rounds by row count. Throws ConfigError
/// for shapes that do not fit.
[[nodiscard]] torch::Tensor row_linear(const torch::Tensor& x, const torch::Tensor& weight,
                                       const torch::Tensor& bias);

/// row_linear with a LibTorch module's parameters.
[[nodiscard]] torch::Tensor row_linear(const torch::Tensor& x, const torch::nn::Linear& linear);

}  // namespace tandem
