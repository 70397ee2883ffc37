#pragma once
// `tandem proxy`: basin steering for a policy served elsewhere. Each observation goes to an
// openpi-protocol server N times; of the N chunks the one with the highest basin reward r is
// returned, with the basin pull applied. FK resampling needs the sampler's intermediate steps,
// which a remote server does not expose; best-of-N needs only its answers.

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>

#include "tandem/serve/endpoint.hpp"
#include "tandem/steering/fk_steering.hpp"

namespace tandem::serve {

/// Where the proxy's upstream is and where positions are in its frames.
struct ProxyOptions {
  std::string upstream;          ///< ws://host:port[/path] of the openpi-protocol server
  std::string upstream_api_key;  ///< sent upstream as `Authorization: Api-Key`, when set
  double upstream_timeout_s = 30.0;
  int samples = 8;  ///< N requests per observation
  /// The observed end-effector position: entries [position_index, position_index + 3) of this
  /// array's last row (tandem's observation/state starts with eef_pos).
  std::string position_key = "observation/state";
  int position_index = 0;
  /// The columns [action_position_index, + 3) of the upstream's `actions` are absolute
  /// end-effector positions (tandem serve's replies; set for another layout).
  int action_position_index = 0;
  std::size_t frame_bytes = 8u << 20;  ///< observation frames accepted by default (8 MiB)
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// Best-of-N over an upstream server:
///
///   auto proxy = std::make_shared<const BestOfNProxy>(steering, ProxyOptions{.upstream = url});
///   PolicyServer server(proxy, ServerConfig{});
class BestOfNProxy final : public Endpoint {
 public:
  /// Connects to the upstream once to read its metadata. Throws ConfigError for invalid
  /// options, Error when the upstream cannot be reached, ProtocolError when its metadata has no
  /// action_horizon.
  BestOfNProxy(FkSteering steering, ProxyOptions options);

  /// The upstream's metadata, with tandem_proxy: {samples, pull, basins, position keys}.
  [[nodiscard]] nlohmann::json metadata() const override;
  [[nodiscard]] std::size_t frame_bytes() const override { return options_.frame_bytes; }
  /// The position key is read (a float array wide enough); every other key travels unread.
  [[nodiscard]] wire::DecodeLimits decode_limits() const override;
  /// A handler with its own upstream connection, opened at its first request.
  [[nodiscard]] std::unique_ptr<RequestHandler> open() const override;

  [[nodiscard]] const FkSteering& steering() const { return steering_; }
  [[nodiscard]] const ProxyOptions& options() const { return options_; }
  /// Rows of the upstream's actions (its metadata's action_horizon).
  [[nodiscard]] int horizon() const { return horizon_; }

 private:
  FkSteering steering_;
  ProxyOptions options_;
  nlohmann::json upstream_metadata_;
  int horizon_ = 0;
};

}  // namespace tandem::serve
