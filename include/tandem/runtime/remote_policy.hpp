#pragma once
// A policy behind an openpi-protocol websocket server (`tandem serve`, or any server that
// announces tandem's observation layout) as a ChunkPolicy, so that tandem's Controller, rollouts
// and metrics run over it unchanged. It lives with the wire codec it shares with the server; the
// runtime module holds the ChunkPolicy interface it implements.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tandem/runtime/chunk_policy.hpp"
#include "tandem/runtime/openpi_client.hpp"
#include "tandem/wire/observation_schema.hpp"

namespace tandem {

/// The API key from $TANDEM_API_KEY (empty when unset): a key kept out of `ps` and shell
/// history, for RemotePolicy's callers.
[[nodiscard]] std::string api_key_from_environment();

/// A remote policy:
///
///   RemotePolicy remote("ws://127.0.0.1:8000");
///   Controller controller(config, remote, robot, rng);
class RemotePolicy final : public ChunkPolicy {
 public:
  /// Connects to ws://host:port[/path] (sending `Authorization: Api-Key <api_key>` when one is
  /// given) and reads the metadata frame. Throws Error when the server cannot be reached within
  /// `timeout_s` or refuses the connection (e.g. 401 for a wrong key), ProtocolError when its
  /// metadata lacks what tandem needs.
  explicit RemotePolicy(const std::string& url, double timeout_s = 10.0,
                        const std::string& api_key = {});

  /// Every dimension absolute: servers answer with absolute targets (openpi's AbsoluteActions).
  [[nodiscard]] ActionMask mask() const override { return ActionMask(); }
  /// Rows per reply (the metadata's action_horizon).
  [[nodiscard]] int horizon() const override;
  [[nodiscard]] std::vector<Camera> cameras() const override;
  /// One request. The server samples (its seed, its steering), guided by RTC toward
  /// `context.planned` after enable_rtc(); `rng` is not used. Throws Error
  /// with the server's message when it answers with an error frame, or on a timeout.
  [[nodiscard]] ChunkDecision decide(const std::deque<ObservationFrame>& history,
                                     const ChunkContext&, Rng& rng) override;
  /// True when the server honours the RTC request fields (metadata `rtc`).
  [[nodiscard]] bool supports_rtc() const { return client_.metadata().contains("rtc"); }
  /// From now on decide() sends the context's plan and delay (the RTC fields), so the server
  /// guides its sampling toward them; off by default, for every strategy but RTC. Throws
  /// ConfigError when the server does not support_rtc().
  void enable_rtc();
  /// The server's metadata.
  [[nodiscard]] const nlohmann::json& metadata() const { return client_.metadata(); }
  /// The server's policy rate (metadata policy_rate_hz, checked; 10 Hz when absent).
  [[nodiscard]] double policy_rate_hz() const { return window_.policy_rate_hz; }
  /// The server's last policy_timing/infer_ms (ms), -1 before the first request.
  [[nodiscard]] double last_infer_ms() const { return last_infer_ms_; }

 private:
  OpenpiClient client_;
  wire::ObservationSchema schema_;
  WindowSpec window_;
  bool send_plan_ = false;              ///< enable_rtc()
  std::vector<ImageSize> image_sizes_;  ///< per image key, from the metadata
  double last_infer_ms_ = -1.0;
};

}  // namespace tandem
