#include "tandem/runtime/local_policy.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "tandem/core/error.hpp"

namespace tandem {

LocalPolicy::LocalPolicy(Policy policy, std::optional<FkSteering> steering, ChunkGuidance guidance,
                         std::optional<Policy> weak)
    : policy_(std::move(policy)),
      steering_(std::move(steering)),
      guidance_(guidance),
      weak_(std::move(weak)) {
  guidance_.rtc.validate();
  guidance_.bid.validate();
  if (weak_ && (weak_->mask() != policy_.mask() ||
                weak_->config().window.t_pred != policy_.config().window.t_pred)) {
    throw ConfigError(
        "BID: the weak policy must predict chunks of the same length and mask as the policy");
  }
}

std::deque<ObservationFrame> rolled_forward(const std::deque<ObservationFrame>& history,
                                            const RobotState& state) {
  std::deque<ObservationFrame> rolled = history;
  if (rolled.empty()) return rolled;
  ObservationFrame& newest = rolled.back();
  newest.robot = state;
  const StateVector v = state.vector();
  const auto replace = [&](const char* key, int first, int size) {
    const auto it = newest.features.find(key);
    if (it != newest.features.end() && it->second.size() == size)
      it->second = v.segment(first, size).cast<float>();
  };
  replace("eef_pos", kX, 3);
  replace("eef_quat", kQx, 4);
  replace("gripper", kGripper, 1);
  return rolled;
}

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

namespace {

ChunkDecision steered_decision(SteeringResult r) {
  ChunkDecision d;
  d.chunk = std::move(r.chunk);
  d.reward = r.chosen.total();
  d.active_basin = r.active_basin;
  d.pull_weight = r.pull_weight;
  if (r.final_chunks.size() > 1) d.particles = std::move(r.final_chunks);
  return d;
}

}  // namespace

ChunkDecision sample_decision(Sampler& sampler, const FkSteering* steering,
                              const RobotState& current, Rng& rng) {
  if (steering) return steered_decision(steering->sample(sampler, current, rng));
  ChunkDecision d;
  d.chunk = sample_base(sampler, rng);
  return d;
}

ChunkDecision LocalPolicy::decide(const std::deque<ObservationFrame>& history,
                                  const ChunkContext& context, Rng& rng) {
  const PolicyObservation obs = policy_observation(
      context.execution_state
          ? rolled_forward(history, RobotState::from_vector(*context.execution_state))
          : history,
      policy_.config().window);
  const auto sampler = policy_.bind(obs);
  const FkSteering* steering = steering_ ? &*steering_ : nullptr;
  const int horizon = policy_.config().window.t_pred;
  const Eigen::Index plan_rows = std::min<Eigen::Index>(context.planned.rows(), horizon);
  ChunkDecision d;
  if (guidance_.kind == ChunkGuidance::Kind::kRtc && plan_rows > 0) {
    RtcSampler guided(*sampler,
                      to_relative(context.planned.topRows(plan_rows), mask(), obs.reference),
                      context.delay_steps, guidance_.rtc);
    d = sample_decision(guided, steering, obs.reference, rng);
  } else if (guidance_.kind == ChunkGuidance::Kind::kBid) {
    const auto absolute = [&](std::vector<ActionChunk> chunks) {
      for (ActionChunk& c : chunks) c = to_absolute(c, mask(), obs.reference);
      return chunks;
    };
    const std::vector<ActionChunk> strong = sample_batch(*sampler, guidance_.bid.samples, rng);
    std::vector<ActionChunk> weak;
    if (weak_) weak = absolute(sample_batch(*weak_->bind(obs), guidance_.bid.samples, rng));
    // the candidates' row 0 runs once the reply arrives, d steps after the request
    const Eigen::Index skip = std::min<Eigen::Index>(context.delay_steps, context.planned.rows());
    const ActionChunk prior = context.planned.bottomRows(context.planned.rows() - skip);
    // with steering: the basin reward as BID's third criterion (steer), the pull on the chosen
    // sample (pull)
    std::optional<SteeringResult> scored;
    std::vector<double> reward;
    if (steering) {
      scored = steering->score_candidates(strong, mask(), obs.reference);
      if (steering->config().steer) {
        for (const RewardTerms& t : scored->final_terms) reward.push_back(t.total());
      }
    }
    const int chosen = bid_select(absolute(strong), weak, prior, guidance_.bid, reward).chosen;
    if (scored) {
      d = steered_decision(steering->choose(std::move(*scored), chosen, mask(), obs.reference));
    } else {
      d.chunk = strong[static_cast<std::size_t>(chosen)];
    }
  } else {
    d = sample_decision(*sampler, steering, obs.reference, rng);
  }
  if (context.execution_state) d.reference = obs.reference;
  return d;
}

}  // namespace tandem
