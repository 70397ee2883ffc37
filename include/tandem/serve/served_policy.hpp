#pragma once
// A trained policy as `tandem serve` offers it: steering, execution settings, observation schema
// and the metadata frame every connection receives first.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>

#include "tandem/control/safety_filter.hpp"
#include "tandem/policy/policy.hpp"
#include "tandem/serve/endpoint.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/wire/observation_schema.hpp"

namespace tandem::serve {

/// How replies are cut from the sampled chunk.
struct ServeOptions {
  /// Unset: reply with the whole chunk (T_p absolute targets, as openpi servers do). Set: the
  /// server executes like tandem's executor: replies hold T_a targets starting at the aligned
  /// t_s* (Eq. 3) against the previous reply's last command, for a client that runs them all.
  std::optional<int> t_exec;
  int max_truncation = 3;  ///< k of Eq. 3
  double speed = 1.0;      ///< the client should run targets at speed x policy rate (metadata)
  /// Every reply passes the safety filter's box and speed limits at the control rate (the one
  /// default set); the tracking bound and the separation limit need the robot's measurement at
  /// each command, so the robot-side Controller applies them (docs/serve.md).
  SafetyLimits limits;
  std::uint64_t seed = 0;  ///< every connection's sampling starts from Rng(seed)
  /// Throws ConfigError naming the field when a value is out of range for a policy with T_p.
  void validate(int t_pred) const;
  /// Seconds between two commands for a policy at `policy_rate_hz`: 1 / (speed x rate).
  [[nodiscard]] double control_period(double policy_rate_hz) const {
    return 1.0 / (speed * policy_rate_hz);
  }
};

/// The shared, read-only part of every connection's session.
class ServedPolicy final : public Endpoint {
 public:
  /// Throws ConfigError when the options do not fit the policy or its observation keys cannot
  /// be served (a delta action mask needs eef_pos in the state).
  ServedPolicy(Policy policy, std::optional<FkSteering> steering, ServeOptions options);

  [[nodiscard]] const Policy& policy() const { return policy_; }
  [[nodiscard]] const FkSteering* steering() const { return steering_ ? &*steering_ : nullptr; }
  [[nodiscard]] const ServeOptions& options() const { return options_; }
  [[nodiscard]] const wire::ObservationSchema& schema() const { return schema_; }
  /// Rows of `actions` in every reply: T_p, or T_a when the server executes.
  [[nodiscard]] int reply_rows() const;
  /// The metadata frame: action_horizon, action_dim, tandem_version, steering settings, the
  /// RTC request fields it honours (`rtc`, with whole-chunk replies only),
  /// safety limits every reply is filtered with (with the step limit as a speed),
  /// observation_shapes and what a tandem client needs to build observations.
  [[nodiscard]] nlohmann::json metadata() const override;
  /// The policy's observation size (ObservationSchema::frame_bytes()).
  [[nodiscard]] std::size_t frame_bytes() const override { return schema_.frame_bytes(); }
  /// The schema's limits: its keys and the RTC fields only, each array checked (shape, dtype)
  /// before it is copied.
  [[nodiscard]] wire::DecodeLimits decode_limits() const override;
  /// True when requests may carry the RTC fields: the server replies with whole chunks.
  [[nodiscard]] bool accepts_rtc() const { return !options_.t_exec.has_value(); }
  /// Batches share this policy's network calls.
  [[nodiscard]] const Policy* batch_policy() const override { return &policy_; }
  /// A Session of this policy.
  [[nodiscard]] std::unique_ptr<RequestHandler> open() const override;

 private:
  Policy policy_;
  std::optional<FkSteering> steering_;
  ServeOptions options_;
  wire::ObservationSchema schema_;
};

}  // namespace tandem::serve
