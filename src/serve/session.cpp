#include "tandem/serve/session.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <optional>

#include "tandem/control/aligner.hpp"
#include "tandem/core/error.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/steering/rtc.hpp"

namespace tandem::serve {

Session::Session(const ServedPolicy& served)
    : served_(served),
      rng_(served.options().seed),
      filter_(served.options().limits,
              served.options().control_period(served.policy().config().window.policy_rate_hz)) {}

std::string Session::reply(const wire::Message& observation, std::span<const std::uint8_t>,
                           ForwardBatch::Seat seat) {
  const auto start = std::chrono::steady_clock::now();
  const SessionReply r = infer(observation, std::move(seat));
  return encode(
      r,
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
}

namespace {

// The RTC request fields, when the client sent them: the committed plan (absolute targets) and
// the delay; throws ProtocolError naming the field when they are malformed.
struct RtcRequest {
  ActionChunk prefix;
  int delay_steps = 0;
};

std::optional<RtcRequest> rtc_request(const wire::Message& m, int t_pred, bool accepted) {
  const auto prefix = m.find(wire::kRtcPrefixKey);
  const auto delay = m.find(wire::kRtcDelayKey);
  const bool has_prefix =
      prefix != m.end() && !std::holds_alternative<std::monostate>(prefix->second);
  const bool has_delay = delay != m.end() && !std::holds_alternative<std::monostate>(delay->second);
  if (!has_prefix && !has_delay) return std::nullopt;
  if (!accepted) {
    throw ProtocolError(fmt::format(
        "\"{}\": this server executes the chunk itself (--t-exec); RTC needs a server that "
        "replies with whole chunks",
        wire::kRtcPrefixKey));
  }
  if (!has_prefix || !has_delay) {
    throw ProtocolError(
        fmt::format("RTC needs both \"{}\" and \"{}\"", wire::kRtcPrefixKey, wire::kRtcDelayKey));
  }
  const auto* array = std::get_if<wire::NdArray>(&prefix->second);
  const auto* steps = std::get_if<std::int64_t>(&delay->second);
  if (!array) throw ProtocolError(fmt::format("\"{}\" must be an array", wire::kRtcPrefixKey));
  if (!steps || *steps < 0 || *steps > t_pred) {
    throw ProtocolError(
        fmt::format("\"{}\" must be an integer in 0..{}", wire::kRtcDelayKey, t_pred));
  }
  // a plain msgpack list arrives as a 1-D array that no header check saw: check it here
  const std::vector<double> v = array->to_doubles(wire::kRtcPrefixKey);
  if (array->shape.size() != 2 || array->shape[1] != kStateDim || array->shape[0] < 1 ||
      array->shape[0] > t_pred ||
      v.size() != static_cast<std::size_t>(array->shape[0]) * kStateDim) {
    throw ProtocolError(fmt::format("\"{}\" must have shape [P, {}] with 1 <= P <= {}, got {}",
                                    wire::kRtcPrefixKey, kStateDim, t_pred, array->shape_text()));
  }
  RtcRequest r;
  r.prefix = Eigen::Map<const ActionChunk>(v.data(), array->shape[0], kStateDim);
  if (!r.prefix.allFinite())
    throw ProtocolError(fmt::format("\"{}\" has a non-finite value", wire::kRtcPrefixKey));
  r.delay_steps = static_cast<int>(*steps);
  return r;
}

}  // namespace

SessionReply Session::infer(const wire::Message& observation, ForwardBatch::Seat seat) {
  const PolicyObservation obs = served_.schema().decode(observation);
  const std::optional<RtcRequest> rtc =
      rtc_request(observation, served_.policy().config().window.t_pred, served_.accepts_rtc());
  const auto start = std::chrono::steady_clock::now();
  auto sampler = seat.bind(served_.policy(), obs);
  ChunkDecision d;
  if (rtc) {
    RtcSampler guided(*sampler, to_relative(rtc->prefix, served_.policy().mask(), obs.reference),
                      rtc->delay_steps, RtcConfig{});
    d = sample_decision(guided, served_.steering(), obs.reference, rng_);
  } else {
    d = sample_decision(*sampler, served_.steering(), obs.reference, rng_);
  }
  SessionReply reply;
  reply.policy_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  const ActionMask& mask = served_.policy().mask();
  const ActionChunk absolute = to_absolute(d.chunk, mask, obs.reference);
  // the orientation is always measured (the state's eef_quat or observation/eef_quat); a state
  // without the gripper: the gripper is taken to be where the chunk starts
  StateVector current = obs.reference.vector();
  if (std::isnan(current(kGripper))) current(kGripper) = absolute(0, kGripper);
  const ServeOptions& o = served_.options();
  const int t_pred = static_cast<int>(absolute.rows());
  reply.actions.resize(served_.reply_rows(), kStateDim);
  // Eq. 3 aligns against the previous reply's last target, but the limits are measured from the
  // observed robot at every request (and it must be inside the box): a robot that was reset or
  // moved between requests is never sent a step from where it used to be.
  const Eigen::Vector3d previous_target = filter_.last_command().head<3>();
  const RobotState observed = RobotState::from_vector(current);
  filter_.reset(observed);
  const bool continues =
      started_ && (previous_target - observed.pose.position).norm() <= filter_.max_step_m();
  if (o.t_exec && continues) {
    reply.aligned_start =
        align_chunk(absolute.topRows(*o.t_exec), previous_target, o.max_truncation);
  }
  for (int i = 0; i < served_.reply_rows(); ++i) {
    const int h = std::min(reply.aligned_start + i, t_pred);
    const FilteredCommand c = filter_.filter(absolute.row(h - 1).transpose());
    reply.actions.row(i) = c.command.transpose();
    reply.safety_events += static_cast<int>(c.events.size());
  }
  started_ = true;
  reply.request = ++requests_;
  reply.reward = d.reward;
  reply.active_basin = d.active_basin;
  reply.pull_weight = d.pull_weight;
  return reply;
}

std::string Session::encode(const SessionReply& reply, double server_ms) {
  wire::MessageWriter w;
  w.map(4);
  w.key("actions");
  w.array(wire::NdArray::from_doubles(
      std::span<const double>(reply.actions.data(), static_cast<std::size_t>(reply.actions.size())),
      {reply.actions.rows(), kStateDim}));
  w.key("policy_timing");
  w.json({{"infer_ms", reply.policy_ms}});
  w.key("server_timing");
  w.json({{"infer_ms", server_ms}});
  w.key("tandem");
  w.json({{"request", reply.request},
          {"aligned_start", reply.aligned_start},
          {"reward", reply.reward},
          {"active_basin", reply.active_basin},
          {"pull_weight", reply.pull_weight},
          {"safety_events", reply.safety_events}});
  return w.bytes();
}

}  // namespace tandem::serve
