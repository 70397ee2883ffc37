#include "tandem/serve/served_policy.hpp"

#include <fmt/format.h>

#include "tandem/core/error.hpp"
#include "tandem/serve/session.hpp"
#include "tandem/steering/rtc.hpp"

namespace tandem::serve {

void ServeOptions::validate(int t_pred) const {
  if (t_exec && (*t_exec < 1 || *t_exec > t_pred)) {
    throw ConfigError(
        fmt::format("serve: --t-exec (T_a) must be in 1..T_p = 1..{}, got {}", t_pred, *t_exec));
  }
  if (max_truncation < 1) {
    throw ConfigError(
        fmt::format("serve: max_truncation (k) must be >= 1, got {}", max_truncation));
  }
  if (!(speed > 0.0) || !std::isfinite(speed))
    throw ConfigError(fmt::format("serve: --speed must be positive, got {}", speed));
  limits.validate();
}

ServedPolicy::ServedPolicy(Policy policy, std::optional<FkSteering> steering, ServeOptions options)
    : policy_(std::move(policy)),
      steering_(std::move(steering)),
      options_(std::move(options)),
      schema_(wire::ObservationSchema::from_policy(policy_)) {
  options_.validate(policy_.config().window.t_pred);
  const ActionMask& mask = policy_.mask();
  if (!schema_.has_position()) {
    throw ConfigError(
        "serve: the policy's state_keys have no eef_pos; the safety filter (and delta actions "
        "and steering) need the robot's observed position");
  }
  for (int i = 3; i < 7; ++i) {
    if (mask.is_delta(i) && !schema_.has_orientation())
      throw ConfigError("serve: delta orientation actions need eef_quat in the state_keys");
  }
  if (mask.is_delta(7) && !schema_.has_gripper())
    throw ConfigError("serve: delta gripper actions need gripper in the state_keys");
}

int ServedPolicy::reply_rows() const {
  return options_.t_exec ? *options_.t_exec : policy_.config().window.t_pred;
}

nlohmann::json ServedPolicy::metadata() const {
  const PolicyConfig& c = policy_.config();
  nlohmann::json steering = {{"steer", false}, {"pull", false}};
  if (steering_) {
    const SteeringConfig& s = steering_->config();
    steering = {{"steer", s.steer},
                {"pull", s.pull},
                {"particles", s.particles},
                {"lambda", s.lambda},
                {"k", s.reward.k},
                {"s", s.reward.s},
                {"p", s.p},
                {"basins", steering_->reward().basins().size()}};
  }
  nlohmann::json execution = {{"mode", options_.t_exec ? "executor" : "chunk"},
                              {"speed", options_.speed},
                              {"max_truncation", options_.max_truncation}};
  if (options_.t_exec) execution["t_exec"] = *options_.t_exec;
  const double period = options_.control_period(c.window.policy_rate_hz);
  nlohmann::json safety = to_json(options_.limits, period);
  // the reply's rows are future targets: the limits that compare with a measurement of the arm
  // at each command belong to the robot-side controller
  safety["server_applies"] = {"workspace", "linear_speed", "angular_speed", "gripper_speed"};
  safety["orientation_from"] =
      schema_.has_orientation() ? "observation/state eef_quat" : "observation/eef_quat";
  nlohmann::json m = schema_.to_json();
  m.update({{"server", "tandem"},
            {"tandem_version", TANDEM_VERSION},
            {"policy",
             {{"name", policy_.meta().config.name},
              {"type", c.model.type == PolicyType::kDit ? "dit" : "flow"},
              {"step", policy_.meta().step}}},
            {"action_horizon", reply_rows()},
            {"action_dim", kStateDim},
            {"action_names", {"x", "y", "z", "qx", "qy", "qz", "qw", "g"}},
            {"action_dtype", "<f8"},
            {"actions", "absolute"},
            {"t_pred", c.window.t_pred},
            {"policy_rate_hz", c.window.policy_rate_hz},
            {"control_rate_hz", 1.0 / period},
            {"execution", execution},
            {"steering", steering},
            {"safety", safety}});
  if (accepts_rtc()) {
    const RtcConfig rtc;
    m["rtc"] = {{"prefix", wire::kRtcPrefixKey},
                {"delay_steps", wire::kRtcDelayKey},
                {"max_rows", c.window.t_pred},
                {"max_guidance", rtc.max_guidance},
                {"schedule", "exp"},
                {"prefix_actions", "absolute"}};
  }
  return m;
}

wire::DecodeLimits ServedPolicy::decode_limits() const {
  wire::DecodeLimits limits = schema_.decode_limits();
  const auto keep = limits.keep_key;
  const auto check = limits.check_array;
  const std::int64_t rows = policy_.config().window.t_pred;
  limits.keep_key = [keep](const std::string& key) {
    return keep(key) || key == wire::kRtcPrefixKey || key == wire::kRtcDelayKey;
  };
  limits.check_array = [check, rows](const std::string& key, const wire::NdArray& header) {
    if (key != wire::kRtcPrefixKey) return check(key, header);
    if ((header.dtype != "<f8" && header.dtype != "<f4") || header.shape.size() != 2 ||
        header.shape[0] < 1 || header.shape[0] > rows || header.shape[1] != kStateDim) {
      throw ProtocolError(fmt::format(
          "\"{}\" must be a float32/float64 array of shape [P, {}] with 1 <= P <= {}, got {} {}",
          key, kStateDim, rows, header.dtype, header.shape_text()));
    }
  };
  return limits;
}

std::unique_ptr<RequestHandler> ServedPolicy::open() const {
  return std::make_unique<Session>(*this);
}

}  // namespace tandem::serve
