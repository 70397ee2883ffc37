#include "tandem/policy/networks.hpp"

#include <fmt/format.h>

#include <Eigen/Core>
#include <cmath>
#include <numbers>
#include <string>

#include "tandem/core/error.hpp"
#include "tandem/policy/row_linear.hpp"

namespace tandem {

namespace {

namespace nn = torch::nn;

nn::LayerNorm layer_norm(int hidden, bool affine) {
  return nn::LayerNorm(nn::LayerNormOptions({hidden}).elementwise_affine(affine).eps(1e-6));
}

nn::Sequential feed_forward(int hidden, int ratio) {
  return nn::Sequential(nn::Linear(hidden, hidden * ratio), nn::GELU(),
                        nn::Linear(hidden * ratio, hidden));
}

nn::Linear zero_linear(int in, int out) {
  nn::Linear l(in, out);
  torch::NoGradGuard guard;
  l->weight.zero_();
  l->bias.zero_();
  return l;
}

// LibTorch's vector loops hand a tensor's last elements (past a multiple of their chunk: 16 floats
// with AVX2, 32 with AVX-512) to scalar code, whose exp, erf and sin may differ from the vector
// code's in the last bit. So that a row's bits do not depend on how many rows share the tensor,
// the element-wise transcendental functions of inference see rows padded to a multiple of 32
// (dit-small's rows, 32 to 256 wide, need none).
constexpr std::int64_t kVectorChunk = 32;

template <class Op>
torch::Tensor row_local(const torch::Tensor& x, Op op) {
  const auto width = x.size(-1);
  if (width % kVectorChunk == 0 || torch::GradMode::is_enabled()) return op(x);
  const auto padded = (width + kVectorChunk - 1) / kVectorChunk * kVectorChunk;
  return op(torch::constant_pad_nd(x, {0, padded - width})).narrow(-1, 0, width);
}

// a Sequential of linear layers and activations: without autograd its products are row_linear's
// and its activations row-local, so that a row's bits do not depend on the other rows
torch::Tensor evaluate(nn::Sequential& sequence, const torch::Tensor& x) {
  torch::Tensor y = x;
  for (nn::AnyModule& module : *sequence) {
    const auto* linear = module.ptr()->as<nn::Linear>();
    y = linear != nullptr ? row_linear(y, linear->weight, linear->bias)
                          : row_local(y, [&](const torch::Tensor& t) { return module.forward(t); });
  }
  return y;
}

// x * (1 + scale) + shift with [B, E] modulation broadcast over tokens
torch::Tensor modulate(const torch::Tensor& x, const torch::Tensor& shift,
                       const torch::Tensor& scale) {
  return x * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1);
}

// sin/cos features of `time` [B] over periods from min_period to max_period (openpi's
// posemb_sincos); DiT uses the same with periods 2 pi .. 2 pi 10^4.
torch::Tensor sincos(const torch::Tensor& time, int width, double min_period, double max_period) {
  const auto options = torch::TensorOptions().dtype(torch::kFloat32);
  const torch::Tensor fraction = torch::linspace(0.0, 1.0, width / 2, options);
  const torch::Tensor period = min_period * torch::pow(max_period / min_period, fraction);
  const torch::Tensor angle =
      time.to(torch::kFloat32).unsqueeze(1) / period.unsqueeze(0) * (2.0 * std::numbers::pi);
  return torch::cat({row_local(angle, [](const torch::Tensor& a) { return torch::sin(a); }),
                     row_local(angle, [](const torch::Tensor& a) { return torch::cos(a); })},
                    1);
}

}  // namespace

AttentionImpl::AttentionImpl(int hidden, int heads) : heads_(heads) {
  q_ = register_module("q", nn::Linear(hidden, hidden));
  k_ = register_module("k", nn::Linear(hidden, hidden));
  v_ = register_module("v", nn::Linear(hidden, hidden));
  out_ = register_module("out", nn::Linear(hidden, hidden));
}

torch::Tensor AttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& memory) {
  return row_linear(attend(row_linear(x, q_), row_linear(memory, k_), row_linear(memory, v_)),
                    out_);
}

torch::Tensor AttentionImpl::attend(const torch::Tensor& q, const torch::Tensor& k,
                                    const torch::Tensor& v) {
  if (!torch::GradMode::is_enabled() && q.device().is_cpu() && q.scalar_type() == torch::kFloat32)
    return attend_cpu(q.contiguous(), k.contiguous(), v.contiguous(), heads_);
  const auto b = q.size(0);
  const auto l = q.size(1);
  const auto s = k.size(1);
  const auto e = q.size(2);
  const auto d = e / heads_;
  const auto split = [&](const torch::Tensor& t, int64_t len) {
    return t.view({t.size(0), len, heads_, d}).transpose(1, 2);
  };
  const torch::Tensor weights = torch::softmax(
      torch::matmul(split(q, l), split(k, s).transpose(-2, -1)) / std::sqrt(static_cast<double>(d)),
      -1);
  return torch::matmul(weights, split(v, s)).transpose(1, 2).reshape({b, l, e});
}

namespace {

// one clone per vector width, picked at load time (ifunc: ELF only); "arch=haswell" is AVX2
// with FMA
#if defined(__x86_64__) && defined(__ELF__)
#define TANDEM_VECTOR_CLONES [[gnu::target_clones("avx512f", "arch=haswell", "default")]]
#else
#define TANDEM_VECTOR_CLONES
#endif

// The two products of one head, each element one float32 fused multiply-add per term in order,
// so that every clone (AVX-512, AVX2, plain x86-64) gives the same bits:
//   scores [l, s] = scale q [l, d] kt [d, s], with q's rows `stride` apart;
//   y [l, d] (rows `stride` apart) = weights [l, s] v [s, d].
TANDEM_VECTOR_CLONES void head_scores(const float* __restrict q, const float* __restrict kt,
                                      float* __restrict scores, std::int64_t l, std::int64_t s,
                                      std::int64_t d, std::int64_t stride, float scale) {
  for (std::int64_t r = 0; r < l; ++r) {
    float* row = scores + (r * s);
    for (std::int64_t j = 0; j < s; ++j) row[j] = 0.0F;
    for (std::int64_t c = 0; c < d; ++c) {
      const float qc = q[(r * stride) + c];
      const float* kc = kt + (c * s);
      for (std::int64_t j = 0; j < s; ++j) row[j] = std::fma(qc, kc[j], row[j]);
    }
    for (std::int64_t j = 0; j < s; ++j) row[j] *= scale;
  }
}

TANDEM_VECTOR_CLONES void head_values(const float* __restrict weights, const float* __restrict v,
                                      float* __restrict y, std::int64_t l, std::int64_t s,
                                      std::int64_t d, std::int64_t stride) {
  for (std::int64_t r = 0; r < l; ++r) {
    float* out = y + (r * stride);
    for (std::int64_t c = 0; c < d; ++c) out[c] = 0.0F;
    for (std::int64_t j = 0; j < s; ++j) {
      const float w = weights[(r * s) + j];
      const float* vj = v + (j * stride);
      for (std::int64_t c = 0; c < d; ++c) out[c] = std::fma(w, vj[c], out[c]);
    }
  }
}

}  // namespace

torch::Tensor attend_cpu(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                         int heads) {
  using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const auto b = q.size(0);
  const auto l = q.size(1);
  const auto s = k.size(1);
  const auto e = q.size(2);
  const auto d = e / heads;
  const float scale = 1.0F / std::sqrt(static_cast<float>(d));
  // every head's scores, then one softmax over all of them (a row's result is its own: the
  // softmax works row by row), then every head's values
  torch::Tensor scores = torch::empty({b, heads, l, s}, q.options());
  Matrix kt(d, s);
  const float* qp = q.data_ptr<float>();
  const float* kp = k.data_ptr<float>();
  float* sp = scores.data_ptr<float>();
  for (int64_t i = 0; i < b; ++i) {
    for (int64_t h = 0; h < heads; ++h) {
      kt = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>(kp + (i * s * e) + (h * d), s, d,
                                                             Eigen::OuterStride<>(e))
               .transpose();
      head_scores(qp + (i * l * e) + (h * d), kt.data(), sp + (((i * heads) + h) * l * s), l, s, d,
                  e, scale);
    }
  }
  const torch::Tensor weights = torch::softmax(scores, -1);
  torch::Tensor y = torch::empty({b, l, e}, q.options());
  const float* wp = weights.data_ptr<float>();
  const float* vp = v.data_ptr<float>();
  float* yp = y.data_ptr<float>();
  for (int64_t i = 0; i < b; ++i) {
    for (int64_t h = 0; h < heads; ++h) {
      head_values(wp + (((i * heads) + h) * l * s), vp + (i * s * e) + (h * d),
                  yp + (i * l * e) + (h * d), l, s, d, e);
    }
  }
  return y;
}

torch::Tensor crop_images(const torch::Tensor& images, int height, int width, bool random) {
  const auto n = images.size(0);
  const auto h = images.size(2);
  const auto w = images.size(3);
  if (height > h || width > w) {
    throw DataError(
        fmt::format("policy: a {} x {} crop does not fit {} x {} images", height, width, h, w));
  }
  if (height == h && width == w) return images;
  if (!random) {
    const auto top = static_cast<int64_t>(std::nearbyint(static_cast<double>(h - height) / 2.0));
    const auto left = static_cast<int64_t>(std::nearbyint(static_cast<double>(w - width) / 2.0));
    return images.narrow(2, top, height).narrow(3, left, width);
  }
  const torch::Tensor tops =
      (torch::rand({n}, torch::kFloat64) * (h - height)).floor().to(torch::kInt64);
  const torch::Tensor lefts =
      (torch::rand({n}, torch::kFloat64) * (w - width)).floor().to(torch::kInt64);
  std::vector<torch::Tensor> crops;
  crops.reserve(static_cast<std::size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    crops.push_back(images[i]
                        .narrow(1, tops[i].item<int64_t>(), height)
                        .narrow(2, lefts[i].item<int64_t>(), width));
  }
  return torch::stack(crops);
}

namespace {

nn::Conv2d conv(int in, int out, int kernel, int stride) {
  nn::Conv2d c(nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2).bias(false));
  // torchvision's ResNet initialisation (Diffusion Policy trains it from there)
  torch::NoGradGuard guard;
  nn::init::kaiming_normal_(c->weight, 0.0, torch::kFanOut, torch::kReLU);
  return c;
}

nn::GroupNorm group_norm(int channels) {
  return nn::GroupNorm(nn::GroupNormOptions(channels / 16, channels).eps(1e-5));
}

}  // namespace

VisualEncoderImpl::VisualEncoderImpl(const VisionConfig& config) : config_(config) {
  stem_ = register_module("stem", conv(3, config.width, 7, 2));
  stem_norm_ = register_module("stem_norm", group_norm(config.width));
  int in = config.width;
  for (std::size_t stage = 0; stage < config.blocks.size(); ++stage) {
    const int out = config.width << stage;
    for (int b = 0; b < config.blocks[stage]; ++b) {
      const int stride = stage > 0 && b == 0 ? 2 : 1;
      const std::string n = fmt::format("stage{}_block{}", stage, b);
      Block block;
      block.conv1 = register_module(n + "_conv1", conv(in, out, 3, stride));
      block.norm1 = register_module(n + "_norm1", group_norm(out));
      block.conv2 = register_module(n + "_conv2", conv(out, out, 3, 1));
      block.norm2 = register_module(n + "_norm2", group_norm(out));
      if (stride != 1 || in != out) {
        block.downsample = register_module(n + "_downsample", conv(in, out, 1, stride));
        block.downsample_norm = register_module(n + "_downsample_norm", group_norm(out));
      }
      blocks_.push_back(block);
      in = out;
    }
  }
  keypoint_maps_ =
      register_module("keypoint_maps", nn::Conv2d(nn::Conv2dOptions(in, config.keypoints, 1)));
  projection_ = register_module("projection", nn::Linear(2 * config.keypoints, config.features));
}

torch::Tensor VisualEncoderImpl::keypoints(const torch::Tensor& images) {
  torch::Tensor x = images;
  if (config_.crop_height > 0) {
    x = crop_images(x, config_.crop_height, config_.crop_width, is_training());
  }
  x = torch::relu(stem_norm_(stem_(x)));
  x = torch::max_pool2d(x, 3, 2, 1);
  for (Block& block : blocks_) {
    const torch::Tensor identity =
        block.downsample ? block.downsample_norm(block.downsample(x)) : x;
    x = torch::relu(block.norm1(block.conv1(x)));
    x = torch::relu(block.norm2(block.conv2(x)) + identity);
  }
  const torch::Tensor maps = keypoint_maps_(x);  // [N, K, h, w]
  const auto n = maps.size(0);
  const auto k = maps.size(1);
  const auto h = maps.size(2);
  const auto w = maps.size(3);
  // softmax over each map's h * w cells (temperature 1), then the expected grid position
  const torch::Tensor attention = torch::softmax(maps.reshape({n, k, h * w}), -1);
  const auto options = maps.options();
  const torch::Tensor xs = torch::linspace(-1.0, 1.0, w, options).repeat({h});
  const torch::Tensor ys = torch::linspace(-1.0, 1.0, h, options).repeat_interleave(w);
  const torch::Tensor expected_x = (attention * xs).sum(-1);
  const torch::Tensor expected_y = (attention * ys).sum(-1);
  return torch::stack({expected_x, expected_y}, -1).reshape({n, 2 * k});  // x0, y0, x1, ...
}

torch::Tensor VisualEncoderImpl::forward(const torch::Tensor& images) {
  return torch::relu(row_linear(keypoints(images), projection_));
}

ObservationEncoderImpl::ObservationEncoderImpl(const PolicyConfig& config, int state_dim) {
  const int e = config.model.hidden;
  state_mlp_ = register_module(
      "state_mlp", nn::Sequential(nn::Linear(state_dim, e), nn::SiLU(), nn::Linear(e, e)));
  for (std::size_t i = 0; i < config.window.image_keys.size(); ++i) {
    const std::string n = "camera" + std::to_string(i);
    cameras_.push_back(register_module(n, VisualEncoder(config.model.vision)));
    camera_tokens_.push_back(
        register_module(n + "_token", nn::Linear(config.model.vision.features, e)));
  }
  const int tokens = config.window.obs_horizon * (1 + static_cast<int>(cameras_.size()));
  position_ = register_parameter("position", torch::randn({1, tokens, e}) * 0.02);
  for (int i = 0; i < config.model.encoder_layers; ++i) {
    const std::string n = "layer" + std::to_string(i);
    Layer layer;
    layer.norm1 = register_module(n + "_norm1", layer_norm(e, true));
    layer.attention = register_module(n + "_attention", Attention(e, config.model.heads));
    layer.norm2 = register_module(n + "_norm2", layer_norm(e, true));
    layer.mlp = register_module(n + "_mlp", feed_forward(e, config.model.mlp_ratio));
    layers_.push_back(layer);
  }
  final_norm_ = register_module("final_norm", layer_norm(e, true));
}

torch::Tensor ObservationEncoderImpl::forward(const ObservationTensors& obs) {
  const auto b = obs.states.size(0);
  const auto h = obs.states.size(1);
  std::vector<torch::Tensor> tokens{evaluate(state_mlp_, obs.states)};  // [B, H, E]
  for (std::size_t i = 0; i < cameras_.size(); ++i) {
    const torch::Tensor& img = obs.images.at(i);
    const torch::Tensor flat = img.reshape({b * h, img.size(2), img.size(3), img.size(4)});
    tokens.push_back(row_linear(cameras_[i](flat), camera_tokens_[i]).view({b, h, -1}));
  }
  torch::Tensor x = torch::cat(tokens, 1) + position_;
  for (Layer& layer : layers_) {
    const torch::Tensor n = layer.norm1(x);
    x = x + layer.attention(n, n);
    x = x + evaluate(layer.mlp, layer.norm2(x));
  }
  return final_norm_(x);
}

PolicyNetworkImpl::PolicyNetworkImpl(const PolicyConfig& config, int state_dim) : config_(config) {
  const int e = config.model.hidden;
  const bool dit = config.model.type == PolicyType::kDit;
  encoder_ = register_module("encoder", ObservationEncoder(config, state_dim));
  action_in_ = register_module("action_in", nn::Linear(kStateDim, e));
  // DiT: timestep MLP; flow: pi0's action-time MLP over [action token, time embedding]
  time_mlp_ = register_module(
      "time_mlp", nn::Sequential(nn::Linear(dit ? e : 2 * e, e), nn::SiLU(), nn::Linear(e, e)));
  action_position_ =
      register_parameter("action_position", torch::randn({1, config.window.t_pred, e}) * 0.02);
  for (int i = 0; i < config.model.decoder_layers; ++i) {
    const std::string n = "block" + std::to_string(i);
    Block block;
    block.norm1 = register_module(n + "_norm1", layer_norm(e, !dit));
    block.self_attention = register_module(n + "_self_attention", Attention(e, config.model.heads));
    block.norm2 = register_module(n + "_norm2", layer_norm(e, !dit));
    block.mlp = register_module(n + "_mlp", feed_forward(e, config.model.mlp_ratio));
    if (dit) {
      block.modulation = register_module(n + "_modulation", zero_linear(e, 6 * e));
    } else {
      block.norm3 = register_module(n + "_norm3", layer_norm(e, true));
      block.cross_attention =
          register_module(n + "_cross_attention", Attention(e, config.model.heads));
    }
    blocks_.push_back(block);
  }
  final_norm_ = register_module("final_norm", layer_norm(e, !dit));
  if (dit) final_modulation_ = register_module("final_modulation", zero_linear(e, 2 * e));
  action_out_ =
      register_module("action_out", dit ? zero_linear(e, kStateDim) : nn::Linear(e, kStateDim));
}

torch::Tensor PolicyNetworkImpl::encode(const ObservationTensors& obs) { return encoder_(obs); }

torch::Tensor PolicyNetworkImpl::time_embedding(const torch::Tensor& time) const {
  const int e = config_.model.hidden;
  if (config_.model.type == PolicyType::kDit) {
    return sincos(time, e, 2.0 * std::numbers::pi, 2.0 * std::numbers::pi * 1e4);
  }
  return sincos(time, e, 4e-3, 4.0);
}

torch::Tensor PolicyNetworkImpl::forward(const torch::Tensor& x, const torch::Tensor& time,
                                         const torch::Tensor& memory) {
  const auto b = x.size(0);
  const torch::Tensor mem = memory.size(0) == b ? memory : memory.expand({b, -1, -1});
  torch::Tensor tokens = row_linear(x, action_in_);
  const torch::Tensor t_emb = time_embedding(time);
  if (config_.model.type == PolicyType::kFlow) {
    const torch::Tensor t_tokens = t_emb.unsqueeze(1).expand({b, tokens.size(1), -1});
    tokens = evaluate(time_mlp_, torch::cat({tokens, t_tokens}, 2)) + action_position_;
    for (Block& block : blocks_) {
      const torch::Tensor n = block.norm1(tokens);
      tokens = tokens + block.self_attention(n, n);
      tokens = tokens + block.cross_attention(block.norm3(tokens), mem);
      tokens = tokens + evaluate(block.mlp, block.norm2(tokens));
    }
    return row_linear(final_norm_(tokens), action_out_);
  }
  const torch::Tensor c = row_local(mem.mean(1) + evaluate(time_mlp_, t_emb),
                                    [](const torch::Tensor& t) { return torch::silu(t); });
  tokens = tokens + action_position_;
  for (Block& block : blocks_) {
    const std::vector<torch::Tensor> m = row_linear(c, block.modulation).chunk(6, 1);
    const torch::Tensor n = modulate(block.norm1(tokens), m[0], m[1]);
    tokens = tokens + m[2].unsqueeze(1) * block.self_attention(n, n);
    tokens =
        tokens + m[5].unsqueeze(1) * evaluate(block.mlp, modulate(block.norm2(tokens), m[3], m[4]));
  }
  const std::vector<torch::Tensor> f = row_linear(c, final_modulation_).chunk(2, 1);
  return row_linear(modulate(final_norm_(tokens), f[0], f[1]), action_out_);
}

}  // namespace tandem
