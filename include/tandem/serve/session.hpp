#pragma once
// One connection's state: its sampling stream and what alignment carries from one request to the
// next (the last commanded target). The active basin is the one nearest the observed position at
// each request (SPEC §5) and is reported with every reply.

#include <optional>
#include <string>

#include "tandem/control/safety_filter.hpp"
#include "tandem/core/random.hpp"
#include "tandem/policy/forward_batch.hpp"
#include "tandem/serve/served_policy.hpp"

namespace tandem::serve {

/// What one request produced.
struct SessionReply {
  ActionChunk actions;    ///< absolute targets [x y z qx qy qz qw g], safety-filtered
  int request = 0;        ///< 1-based number of the request within the session
  int aligned_start = 1;  ///< t_s* when the server executes (1 otherwise)
  double reward = -1.0;   ///< steering reward of the chosen particle (-1: not steered)
  int active_basin = -1;
  double pull_weight = 0.0;
  int safety_events = 0;  ///< interventions of the safety filter in this reply
  double policy_ms = 0.0;
};

/// Turns observations into replies for one client. Not thread-safe: one request at a time.
class Session final : public RequestHandler {
 public:
  explicit Session(const ServedPolicy& served);
  /// Checks and runs one observation; with a seat of a ForwardBatch its network calls join the
  /// batch's (same reply, bit for bit). Throws ProtocolError naming the key for an observation
  /// that does not fit, SafetyError when the observed state is outside the workspace box.
  SessionReply infer(const wire::Message& observation, ForwardBatch::Seat seat = {});
  /// infer() and encode(): the reply frame, timed from this call.
  [[nodiscard]] std::string reply(const wire::Message& observation,
                                  std::span<const std::uint8_t> frame,
                                  ForwardBatch::Seat seat) override;
  /// The reply frame: actions (float64), policy_timing, server_timing and tandem's own fields.
  [[nodiscard]] static std::string encode(const SessionReply& reply, double server_ms);
  /// Requests answered so far.
  [[nodiscard]] int requests() const { return requests_; }

 private:
  const ServedPolicy& served_;
  Rng rng_;
  SafetyFilter filter_;
  bool started_ = false;  ///< a reply went out (the filter holds its last command)
  int requests_ = 0;
};

}  // namespace tandem::serve
