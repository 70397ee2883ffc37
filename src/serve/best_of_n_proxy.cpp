#include "tandem/serve/best_of_n_proxy.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>

#include "tandem/core/error.hpp"
#include "tandem/runtime/openpi_client.hpp"

namespace tandem::serve {

void ProxyOptions::validate() const {
  if (upstream.empty()) throw ConfigError("proxy: --upstream is required (ws://host:port)");
  if (samples < 1 || samples > 64)
    throw ConfigError(fmt::format("proxy: --samples must be in 1..64, got {}", samples));
  if (!(upstream_timeout_s > 0.0) || !std::isfinite(upstream_timeout_s)) {
    throw ConfigError(
        fmt::format("proxy: the upstream time-out must be positive, got {}", upstream_timeout_s));
  }
  if (position_key.empty()) throw ConfigError("proxy: --position-key must name an array");
  if (position_index < 0 || action_position_index < 0 || position_index > 65536 ||
      action_position_index > 65536) {
    throw ConfigError(
        fmt::format("proxy: --position-index and --action-position-index must be in 0..65536, "
                    "got {} and {}",
                    position_index, action_position_index));
  }
  if (frame_bytes < 1024)
    throw ConfigError(fmt::format("proxy: frame_bytes must be >= 1024, got {}", frame_bytes));
}

namespace {

std::span<const std::uint8_t> bytes_of(const std::string& s) {
  return {reinterpret_cast<const std::uint8_t*>(s.data()), s.size()};
}

// the array's rows as [rows, width]; a 1-D array is one row
std::pair<std::int64_t, std::int64_t> rows_and_width(const wire::NdArray& a) {
  if (a.shape.size() == 1) return {1, a.shape[0]};
  if (a.shape.size() == 2) return {a.shape[0], a.shape[1]};
  return {0, 0};
}

// refuses a position array that is not float, [D] or [H, D] with the position inside each row,
// or larger than a state can be; from its header (before its data is copied) or once decoded
void check_position_array(const std::string& key, const wire::NdArray& a, const ProxyOptions& o) {
  const auto [rows, width] = rows_and_width(a);
  if ((a.dtype != "<f4" && a.dtype != "<f8") || rows < 1 || width < o.position_index + 3 ||
      rows * width > (1 << 16)) {
    throw ProtocolError(fmt::format(
        "\"{}\" has dtype {} and shape {}, expected a float32 or float64 array [D] or [H, D] "
        "with D >= {} (the end-effector position from entry {}; tandem proxy --position-index)",
        key, a.dtype, a.shape_text(), o.position_index + 3, o.position_index));
  }
}

// the observed end-effector position: three entries of the position array's last row
Eigen::Vector3d observed_position(const wire::Message& observation, const ProxyOptions& o) {
  const auto it = observation.find(o.position_key);
  const wire::NdArray* a =
      it == observation.end() ? nullptr : std::get_if<wire::NdArray>(&it->second);
  if (!a) {
    throw ProtocolError(fmt::format(
        "proxy: the observation has no numpy array \"{}\" holding the end-effector position "
        "(tandem proxy --position-key)",
        o.position_key));
  }
  // a plain list or numpy scalar decodes without passing check_array
  check_position_array(o.position_key, *a, o);
  const auto [rows, width] = rows_and_width(*a);
  const std::vector<double> values = a->to_doubles(o.position_key);
  const std::size_t at = static_cast<std::size_t>((rows - 1) * width + o.position_index);
  const Eigen::Vector3d p(values[at], values[at + 1], values[at + 2]);
  if (!p.allFinite()) {
    throw ProtocolError(
        fmt::format("proxy: the end-effector position in \"{}\" is not finite", o.position_key));
  }
  return p;
}

// the upstream reply's actions, checked: a float array [T, D] with the position columns
wire::NdArray upstream_actions(const wire::Message& reply, const ProxyOptions& o, int horizon) {
  const auto it = reply.find("actions");
  const wire::NdArray* a = it == reply.end() ? nullptr : std::get_if<wire::NdArray>(&it->second);
  if (!a || a->shape.size() != 2 || a->shape[0] != horizon ||
      a->shape[1] < o.action_position_index + 3) {
    throw ProtocolError(fmt::format(
        "proxy: the upstream {} answered without \"actions\" of shape [{}, >= {}]{}", o.upstream,
        horizon, o.action_position_index + 3, a ? ", got " + a->shape_text() : ""));
  }
  return *a;
}

// the last non-empty line of an upstream's error, at most 300 bytes: openpi's Python server sends
// its whole traceback, whose last line is the exception; the rest is not the client's business
std::string last_line(const std::string& text) {
  const auto end = text.find_last_not_of(" \t\r\n");
  if (end == std::string::npos) return "(no message)";
  const auto newline = text.find_last_of('\n', end);
  const std::size_t begin = newline == std::string::npos ? 0 : newline + 1;
  return text.substr(begin, std::min<std::size_t>(end + 1 - begin, 300));
}

// an upstream reply's fields other than the actions are passed on as they came, unread
wire::DecodeLimits actions_only() {
  wire::DecodeLimits limits;
  limits.keep_key = [](const std::string& key) { return key == "actions"; };
  return limits;
}

class ProxyHandler final : public RequestHandler {
 public:
  explicit ProxyHandler(const BestOfNProxy& proxy) : proxy_(proxy) {}

  std::string reply(const wire::Message& observation, std::span<const std::uint8_t> frame,
                    ForwardBatch::Seat /*seat*/) override {
    const ProxyOptions& o = proxy_.options();
    RobotState current;
    current.pose.position = observed_position(observation, o);
    if (!upstream_) upstream_.emplace(o.upstream, o.upstream_timeout_s, o.upstream_api_key);
    const int horizon = proxy_.horizon();

    const auto start = std::chrono::steady_clock::now();
    const std::string request(reinterpret_cast<const char*>(frame.data()), frame.size());
    std::vector<std::string> replies;
    std::vector<std::vector<std::int64_t>> shapes;
    std::vector<std::vector<double>> values;  // each reply's actions, row-major
    std::vector<ActionChunk> candidates;
    // entry k of the position in row h of a reply's actions
    const auto position = [&o](std::int64_t width, int h, int k) {
      return static_cast<std::size_t>(h * width + o.action_position_index + k);
    };
    for (int i = 0; i < o.samples; ++i) {
      try {
        replies.push_back(upstream_->infer(request));
      } catch (const ServerError& e) {
        throw Error(fmt::format("proxy: the upstream {} answered with an error: {}", o.upstream,
                                last_line(e.text())));
      }
      const wire::NdArray a = upstream_actions(
          wire::decode_message(bytes_of(replies.back()), actions_only()), o, horizon);
      values.push_back(a.to_doubles("actions"));
      shapes.push_back(a.shape);
      // every column, not only the positions: the reply goes to a robot as it came
      if (!std::all_of(values.back().begin(), values.back().end(),
                       [](double v) { return std::isfinite(v); }))
        throw ProtocolError(fmt::format("proxy: the upstream {} sent NaN/Inf actions", o.upstream));
      ActionChunk chunk = ActionChunk::Zero(horizon, kStateDim);
      for (int h = 0; h < horizon; ++h) {
        for (int k = 0; k < 3; ++k) chunk(h, k) = values.back()[position(a.shape[1], h, k)];
      }
      candidates.push_back(std::move(chunk));
    }
    const double upstream_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();

    const SteeringResult r = proxy_.steering().best_of(candidates, ActionMask(), current);
    if (!r.chunk.allFinite())
      throw ProtocolError("proxy: the pull toward the basin gave NaN/Inf positions");
    const auto chosen = static_cast<std::size_t>(r.chosen_particle);
    // the chosen reply as it came, its actions' positions replaced by the pulled ones
    std::vector<double>& picked = values[chosen];
    for (int h = 0; h < horizon; ++h) {
      for (int k = 0; k < 3; ++k) picked[position(shapes[chosen][1], h, k)] = r.chunk(h, k);
    }
    nlohmann::json rewards = nlohmann::json::array();
    for (const RewardTerms& t : r.final_terms) rewards.push_back(t.total());
    auto entries = wire::message_entries(bytes_of(replies[chosen]));
    std::erase_if(entries, [](const auto& e) { return e.first == "tandem_proxy"; });
    wire::MessageWriter w;
    w.map(entries.size() + 1);
    for (const auto& [key, value] : entries) {
      w.key(key);
      if (key == "actions") {
        w.array(wire::NdArray::from_doubles(picked, shapes[chosen]));
      } else {
        w.packed(value);
      }
    }
    w.key("tandem_proxy");
    w.json({{"samples", o.samples},
            {"chosen", r.chosen_particle},
            {"reward", r.chosen.total()},
            {"rewards", rewards},
            {"active_basin", r.active_basin},
            {"pull_weight", r.pull_weight},
            {"upstream_ms", upstream_ms}});
    return w.bytes();
  }

 private:
  const BestOfNProxy& proxy_;
  std::optional<OpenpiClient> upstream_;
};

}  // namespace

BestOfNProxy::BestOfNProxy(FkSteering steering, ProxyOptions options)
    : steering_(std::move(steering)), options_(std::move(options)) {
  options_.validate();
  const OpenpiClient upstream(options_.upstream, options_.upstream_timeout_s,
                              options_.upstream_api_key);
  upstream_metadata_ = upstream.metadata();
  if (!upstream_metadata_.is_object()) {
    throw ProtocolError(
        fmt::format("proxy: the upstream {}'s metadata is not a map", options_.upstream));
  }
  const auto& horizon = upstream_metadata_["action_horizon"];
  if (!horizon.is_number_integer() || horizon.get<int>() < 1) {
    throw ProtocolError(fmt::format(
        "proxy: the upstream {} announces no action_horizon in its metadata", options_.upstream));
  }
  horizon_ = horizon.get<int>();
}

nlohmann::json BestOfNProxy::metadata() const {
  nlohmann::json m = upstream_metadata_;
  // the pull moves the targets after the upstream filtered them: what its filter promised about
  // steps no longer holds, so the proxy promises nothing (the robot side filters: tandem's
  // Controller always does)
  if (m.contains("safety") && m["safety"].is_object()) {
    m["safety"]["server_applies"] = nlohmann::json::array();
    m["safety"]["proxy"] =
        "tandem proxy changed the upstream's filtered targets (best-of-N, basin pull): filter "
        "them on the robot side";
  }
  m["tandem_proxy"] = {{"samples", options_.samples},
                       {"selection", "best-of-N by the basin reward r"},
                       {"pull", steering_.config().pull},
                       {"pull_exponent", steering_.config().p},
                       {"basins", steering_.reward().basins().size()},
                       {"position_key", options_.position_key},
                       {"position_index", options_.position_index},
                       {"action_position_index", options_.action_position_index}};
  return m;
}

wire::DecodeLimits BestOfNProxy::decode_limits() const {
  wire::DecodeLimits limits = wire::observation_limits();  // as tandem serve's
  limits.keep_key = [key = options_.position_key](const std::string& k) { return k == key; };
  limits.check_array = [o = options_](const std::string& key, const wire::NdArray& header) {
    if (key == o.position_key) check_position_array(key, header, o);
  };
  return limits;
}

std::unique_ptr<RequestHandler> BestOfNProxy::open() const {
  return std::make_unique<ProxyHandler>(*this);
}

}  // namespace tandem::serve
