#include "tandem/runtime/local_policy.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"

namespace tandem {

LocalPolicy::LocalPolicy(Policy policy, std::optional<FkSteering> steering)
    : policy_(std::move(policy)), steering_(std::move(steering)) {}

std::vector<Camera> LocalPolicy::cameras() const {
  return policy_cameras(policy_.config().window.image_keys, policy_.image_sizes());
}

std::vector<Camera> policy_cameras(const std::vector<std::string>& image_keys,
                                   const std::vector<ImageSize>& sizes) {
  std::vector<Camera> cameras;
  for (std::size_t i = 0; i < image_keys.size(); ++i) {
    const std::string& key = image_keys[i];
    if (!key.ends_with("_image")) {
      throw ConfigError(
          fmt::format("policy image key \"{}\" must name a camera as <camera>_image", key));
    }
    cameras.push_back({key.substr(0, key.size() - 6), sizes.at(i).height, sizes.at(i).width});
  }
  return cameras;
}

PolicyObservation policy_observation(const std::deque<ObservationFrame>& history,
                                     const WindowSpec& w) {
  if (history.empty()) throw DataError("policy: no observation yet");
  const int h_obs = w.obs_horizon;
  const double now = history.back().time;
  std::vector<const ObservationFrame*> frames;
  for (int h = 0; h < h_obs; ++h) {
    const double target = now - (h_obs - 1 - h) / w.policy_rate_hz;
    const ObservationFrame* chosen = &history.front();
    for (const ObservationFrame& f : history) {
      if (f.time <= target + 1e-6) chosen = &f;
    }
    frames.push_back(chosen);
  }
  PolicyObservation o;
  o.reference = history.back().robot;
  std::vector<float> values;
  for (const ObservationFrame* f : frames) {
    for (const std::string& key : w.state_keys) {
      const auto it = f->features.find(key);
      if (it == f->features.end()) {
        throw DataError(
            fmt::format("policy: the observation has no key \"{}\" that the policy's "
                        "state_keys need (another task?)",
                        key));
      }
      values.insert(values.end(), it->second.data(), it->second.data() + it->second.size());
    }
  }
  o.states =
      Eigen::Map<const FrameMatrix>(values.data(), 1, static_cast<Eigen::Index>(values.size()));
  for (const std::string& key : w.image_keys) {
    ImageSeries s;
    for (const ObservationFrame* f : frames) {
      const Image* image = f->image(key);
      if (!image) throw DataError(fmt::format("policy: no camera image \"{}\"", key));
      s.height = image->height;
      s.width = image->width;
      s.pixels.insert(s.pixels.end(), image->pixels.begin(), image->pixels.end());
    }
    o.images.push_back(std::move(s));
  }
  return o;
}

ChunkDecision sample_decision(Sampler& sampler, const FkSteering* steering,
                              const RobotState& current, Rng& rng) {
  ChunkDecision d;
  if (!steering) {
    d.chunk = sample_base(sampler, rng);
    return d;
  }
  const SteeringResult r = steering->sample(sampler, current, rng);
  d.chunk = r.chunk;
  d.reward = r.chosen.total();
  d.active_basin = r.active_basin;
  d.pull_weight = r.pull_weight;
  return d;
}

ChunkDecision LocalPolicy::decide(const std::deque<ObservationFrame>& history, Rng& rng) {
  const PolicyObservation obs = policy_observation(history, policy_.config().window);
  const auto sampler = policy_.bind(obs);
  return sample_decision(*sampler, steering_ ? &*steering_ : nullptr, obs.reference, rng);
}

}  // namespace tandem
