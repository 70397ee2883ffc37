#include "tandem/runtime/remote_policy.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>

#include "tandem/core/error.hpp"
#include "tandem/runtime/local_policy.hpp"

namespace tandem {

std::string api_key_from_environment() {
  const char* key = std::getenv("TANDEM_API_KEY");
  return key ? key : "";
}

RemotePolicy::RemotePolicy(const std::string& url, double timeout_s, const std::string& api_key)
    : client_(url, timeout_s, api_key) {
  const nlohmann::json& metadata = client_.metadata();
  schema_ = wire::ObservationSchema::from_metadata(metadata);
  window_.obs_horizon = schema_.obs_horizon();
  window_.state_keys = schema_.state_keys();
  if (metadata.contains("policy_rate_hz")) {
    const nlohmann::json& rate = metadata["policy_rate_hz"];
    if (!rate.is_number() || !(rate.get<double>() > 0.0) || !std::isfinite(rate.get<double>())) {
      throw ProtocolError(
          fmt::format("remote policy {}: metadata policy_rate_hz must be a positive number, got {}",
                      url, rate.dump()));
    }
    window_.policy_rate_hz = rate.get<double>();
  }
  window_.image_keys = schema_.image_keys();
  for (const std::string& key : window_.image_keys) {
    // from_metadata checked one field per image key, of shape [H, height, width, 3]
    const auto f = std::find_if(schema_.fields().begin(), schema_.fields().end(),
                                [&](const wire::Field& field) { return field.input == key; });
    image_sizes_.push_back({static_cast<int>(f->shape[1]), static_cast<int>(f->shape[2])});
  }
  if (!metadata.contains("action_horizon") || !metadata["action_horizon"].is_number_integer())
    throw ProtocolError(fmt::format("remote policy {}: metadata has no action_horizon", url));
}

void RemotePolicy::enable_rtc() {
  if (!supports_rtc()) {
    throw ConfigError(fmt::format(
        "remote policy {}: the server does not take the RTC fields (a tandem serve without "
        "--t-exec does)",
        client_.url()));
  }
  send_plan_ = true;
}

int RemotePolicy::horizon() const { return client_.metadata()["action_horizon"].get<int>(); }

std::vector<Camera> RemotePolicy::cameras() const {
  return policy_cameras(window_.image_keys, image_sizes_);
}

ChunkDecision RemotePolicy::decide(const std::deque<ObservationFrame>& history,
                                   const ChunkContext& context, Rng& /*rng*/) {
  const PolicyObservation obs = policy_observation(history, window_);
  wire::MessageWriter writer;
  const Eigen::Index plan_rows = std::min<Eigen::Index>(context.planned.rows(), horizon());
  const bool rtc = send_plan_ && plan_rows > 0;
  schema_.encode(obs, "", writer, rtc ? 2 : 0);
  if (rtc) {
    const ActionChunk prefix = context.planned.topRows(plan_rows);
    writer.key(wire::kRtcPrefixKey);
    writer.array(wire::NdArray::from_doubles(
        std::span<const double>(prefix.data(), static_cast<std::size_t>(prefix.size())),
        {plan_rows, kStateDim}));
    writer.key(wire::kRtcDelayKey);
    // a slow reply must not turn the next request into a protocol error: the delay past the plan
    // freezes nothing more (RTC clamps start to end)
    writer.json(std::min<Eigen::Index>(context.delay_steps, plan_rows));
  }
  const std::string frame = client_.infer(writer.bytes());
  const wire::Message reply = wire::decode_message(std::span<const std::uint8_t>(
      reinterpret_cast<const std::uint8_t*>(frame.data()), frame.size()));
  const auto it = reply.find("actions");
  const wire::NdArray* actions =
      it == reply.end() ? nullptr : std::get_if<wire::NdArray>(&it->second);
  if (!actions || actions->shape.size() != 2 || actions->shape[1] != kStateDim ||
      actions->shape[0] != horizon()) {
    throw ProtocolError(fmt::format(
        "remote policy {}: the reply needs \"actions\" of shape [{}, "
        "{}]{}",
        client_.url(), horizon(), kStateDim, actions ? ", got " + actions->shape_text() : ""));
  }
  const std::vector<double> values = actions->to_doubles("actions");
  ChunkDecision d;
  d.chunk = Eigen::Map<const ActionChunk>(values.data(), horizon(), kStateDim);
  if (!d.chunk.allFinite())
    throw ProtocolError(fmt::format("remote policy {}: the actions hold NaN/Inf", client_.url()));
  const auto number = [&](const char* key, double fallback) {
    const auto f = reply.find(key);
    if (f == reply.end()) return fallback;
    if (const auto* x = std::get_if<double>(&f->second)) return *x;
    if (const auto* n = std::get_if<std::int64_t>(&f->second)) return static_cast<double>(*n);
    return fallback;
  };
  // behind tandem proxy, the proxy's choice is what was executed, not the upstream's sample
  d.reward = number("tandem_proxy/reward", number("tandem/reward", -1.0));
  const double basin = number("tandem_proxy/active_basin", number("tandem/active_basin", -1.0));
  d.active_basin = basin >= 0.0 && basin < 1e6 ? static_cast<int>(basin) : -1;
  d.pull_weight = number("tandem_proxy/pull_weight", number("tandem/pull_weight", 0.0));
  last_infer_ms_ = number("policy_timing/infer_ms", -1.0);
  return d;
}

}  // namespace tandem
