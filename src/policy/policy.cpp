#include "tandem/policy/policy.hpp"

#include <fmt/format.h>

#include <cstring>

#include "tandem/core/error.hpp"
#include "tandem/policy/ddim_sampler.hpp"
#include "tandem/policy/flow_sampler.hpp"
#include "tandem/policy/networks.hpp"
#include "tandem/policy/row_linear.hpp"

namespace tandem {

ObservationTensors observation_tensors(const Normalizer& normalizer, int obs_horizon,
                                       const FrameMatrix& states,
                                       const std::vector<ImageSeries>& images) {
  const int state_dim = normalizer.dims();
  if (states.cols() != obs_horizon * state_dim) {
    throw DataError(
        fmt::format("policy: expected {} x {} = {} state values per observation, got {}",
                    obs_horizon, state_dim, obs_horizon * state_dim, states.cols()));
  }
  if (!states.allFinite()) throw DataError("policy: the observation state holds NaN or Inf values");
  const auto b = states.rows();
  const Eigen::MatrixXd raw =
      Eigen::Map<const FrameMatrix>(states.data(), b * obs_horizon, state_dim).cast<double>();
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> normalized =
      normalizer.normalize(raw).cast<float>();
  ObservationTensors out;
  out.states = torch::from_blob(const_cast<float*>(normalized.data()), {b, obs_horizon, state_dim},
                                torch::kFloat32)
                   .clone();
  for (const ImageSeries& series : images) {
    if (static_cast<Eigen::Index>(series.frames()) != b * obs_horizon) {
      throw DataError(fmt::format("policy: expected {} image frames per camera, got {}",
                                  b * obs_horizon, series.frames()));
    }
    const torch::Tensor bytes =
        torch::from_blob(const_cast<std::uint8_t*>(series.pixels.data()),
                         {b, obs_horizon, series.height, series.width, 3}, torch::kUInt8);
    out.images.push_back(
        bytes.permute({0, 1, 4, 2, 3}).to(torch::kFloat32).div(127.5).sub(1.0).contiguous());
  }
  return out;
}

PolicyObservation window_observation(const WindowSet& windows, int index,
                                     const std::vector<std::string>& image_keys) {
  if (index < 0 || index >= windows.size()) {
    throw DataError(
        fmt::format("window index {} is out of range 0..{}", index, windows.size() - 1));
  }
  PolicyObservation o;
  o.states = windows.states.row(index);
  o.reference = RobotState::from_vector(windows.reference.row(index).transpose().cast<double>());
  o.images = windows.gather_images(image_keys, {index});
  return o;
}

Policy Policy::load(const std::filesystem::path& path) {
  const std::filesystem::path dir = resolve_checkpoint(path);
  CheckpointMeta meta = read_checkpoint_meta(dir);
  PolicyNetwork network(meta.config.policy, meta.state_dim);
  load_weights(*network, dir / "ema.pt");
  return Policy(std::move(meta), network);
}

Policy::Policy(CheckpointMeta meta, PolicyNetwork network)
    : meta_(std::make_shared<const CheckpointMeta>(std::move(meta))),
      image_sizes_(tandem::image_sizes(*meta_)),
      network_(network.ptr()) {
  network_->eval();
  row_linear_pack(*network_);  // a Policy's weights do not change
}

ChunkCodec chunk_codec(const PolicyConfig& config, const Normalizer& actions) {
  ChunkCodec c;
  c.actions = actions;
  c.horizon = config.window.t_pred;
  c.mask = config.window.mask;
  c.clip = config.model.type == PolicyType::kDit && config.clip_sample;
  return c;
}

ChunkCodec Policy::codec() const { return chunk_codec(config(), meta_->actions); }

torch::Tensor Policy::forward(const torch::Tensor& x, const torch::Tensor& t,
                              const torch::Tensor& memory) const {
  torch::InferenceMode inference;  // row_linear's products, whoever calls
  return network_->forward(x, t, memory);
}

std::unique_ptr<Sampler> Policy::bind(const PolicyObservation& observation) const {
  // the call holds the weights itself, so that a sampler never refers back to this Policy
  return bind(observation, [network = network_](const torch::Tensor& x, const torch::Tensor& t,
                                                const torch::Tensor& memory) mutable {
    return network->forward(x, t, memory);
  });
}

std::unique_ptr<Sampler> Policy::bind(const PolicyObservation& observation,
                                      NetworkCall call) const {
  const PolicyConfig& c = config();
  if (observation.images.size() != c.window.image_keys.size()) {
    throw DataError(fmt::format("policy: expected {} camera images per observation, got {}",
                                c.window.image_keys.size(), observation.images.size()));
  }
  for (std::size_t i = 0; i < observation.images.size(); ++i) {
    const ImageSeries& series = observation.images[i];
    const ImageSize& trained = image_sizes_[i];
    if (series.height != trained.height || series.width != trained.width) {
      throw DataError(fmt::format(
          "policy: camera image \"{}\" is {} x {} (height x width), the policy was trained on "
          "{} x {}: render or resize the camera to the checkpoint's size",
          c.window.image_keys[i], series.height, series.width, trained.height, trained.width));
    }
  }
  torch::InferenceMode guard;
  const ObservationTensors obs = observation_tensors(meta_->states, c.window.obs_horizon,
                                                     observation.states, observation.images);
  const torch::Tensor memory = network_->encode(obs);
  const int horizon = c.window.t_pred;
  Denoiser denoiser = [call = std::move(call), memory, horizon](const ParticleBatch& x,
                                                                double time) {
    torch::InferenceMode inference;
    const auto m = x.rows();
    const torch::Tensor input =
        torch::from_blob(const_cast<double*>(x.data()), {m, horizon, kStateDim}, torch::kFloat64)
            .to(torch::kFloat32);
    const torch::Tensor t = torch::full({m}, time, torch::kFloat32);
    const torch::Tensor out = call(input, t, memory).to(torch::kFloat64).contiguous();
    ParticleBatch result(m, horizon * kStateDim);
    std::memcpy(result.data(), out.data_ptr<double>(),
                sizeof(double) * static_cast<std::size_t>(result.size()));
    return result;
  };
  if (c.model.type == PolicyType::kDit) {
    return std::make_unique<DdimSampler>(c.diffusion, std::move(denoiser), codec());
  }
  return std::make_unique<FlowSampler>(c.flow_steps, std::move(denoiser), codec());
}

}  // namespace tandem
