#pragma once
// `tandem serve`: the openpi websocket policy protocol (SPEC §10) on Boost.Beast. Each connection
// gets the metadata frame, then one reply per observation frame; every connection has its own
// Session; inference runs on one worker queue, which samples the requests waiting together in
// one batch (InferenceQueue).

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "tandem/policy/forward_batch.hpp"
#include "tandem/serve/endpoint.hpp"
#include "tandem/serve/served_policy.hpp"

namespace tandem::serve {

/// The optional observation field a client may send for --max-staleness-ms: when the
/// observation was measured, in seconds since the Unix epoch, on a clock synchronised with the
/// server's (NTP or PTP; the same machine needs nothing).
inline constexpr const char* kObservationTimeKey = "observation/unix_time_s";

/// Network settings.
struct ServerConfig {
  std::string host = "127.0.0.1";
  unsigned short port = 8000;  ///< 0: any free port (see PolicyServer::port())
  /// Larger observation frames are refused while they arrive; 0: the policy's own observation
  /// size (ObservationSchema::frame_bytes(), e.g. 65 KiB for a state policy).
  std::size_t max_frame_bytes = 0;
  double request_timeout_s = 10.0;  ///< a started frame must arrive within this
  /// A connection that sends no observation for this long is closed (1000), even when it
  /// answers pings; a peer that answers nothing at all is dropped as well.
  double idle_timeout_s = 300.0;
  /// Further websocket upgrades get HTTP 503. TCP connections of any kind (websockets, ones
  /// still sending their HTTP request, health checks) are capped at 4 x this + 16: one more is
  /// closed at once, so idle sockets cannot take the process's file descriptors.
  int max_connections = 8;
  /// Requests waiting for the inference threads; a request beyond it is refused with "busy" and
  /// close code 1013 (try again later) instead of growing the queue.
  int max_queue = 8;
  /// Requests (or batches of them) inferred at the same time, each on its own thread: one core
  /// each. Requests of one connection never overlap (the next is read after the reply).
  int inference_threads = 1;
  /// Up to this many waiting requests are sampled together, one forward pass per denoising step
  /// for all of them (each keeps its RNG, steering and pull; replies bit for bit as one at a
  /// time where row_linear_available(), else to float32 rounding: docs/serve.md). 1: one at a
  /// time. Endpoints without a policy of their own (a proxy) always serve one at a time.
  int max_batch = 4;
  /// After the first request of a batch, wait this long for more (0: take those already waiting,
  /// which adds no latency), or until every open connection has a request queued or running.
  double batch_window_ms = 0.0;
  /// > 0: an observation whose kObservationTimeKey is older than this when inference starts (or
  /// further than this in the future: unsynchronised clocks) is refused. Observations without
  /// the field are served as before.
  double max_staleness_ms = 0.0;
  /// Non-empty: websocket upgrades must carry `Authorization: Api-Key <api_key>` (what openpi's
  /// WebsocketClientPolicy(..., api_key=...) sends); others get HTTP 401. /healthz stays open.
  std::string api_key;
  /// Threads for network I/O (inference has its own). One serves thousands of requests/s; with a
  /// second, batched serving on 2 cores was 3-4 % slower (docs/benchmarks.md "One network
  /// thread").
  int io_threads = 1;
  std::function<void(const std::string&)> log;  ///< one line per event; none: silent
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// Counters since start.
struct ServerStats {
  std::uint64_t connections = 0;  ///< websocket connections accepted
  std::uint64_t requests = 0;     ///< replies sent
  std::uint64_t errors = 0;       ///< connections closed after an error frame (1011, 1013)
  std::uint64_t refused = 0;      ///< upgrades refused: wrong API key (401) or full (503)
  std::uint64_t batched = 0;      ///< requests sampled in a batch of two or more
};

/// A websocket server for one Endpoint (a ServedPolicy, a BestOfNProxy):
///
///   PolicyServer server(served, ServerConfig{});   // binds and listens
///   server.stop_on_signals();                       // SIGINT / SIGTERM end run()
///   server.run();
class PolicyServer {
 public:
  /// Binds host:port; throws Error when the address is unusable (e.g. the port is taken).
  PolicyServer(std::shared_ptr<const Endpoint> endpoint, ServerConfig config);
  /// Stops and joins every thread.
  ~PolicyServer();
  PolicyServer(const PolicyServer&) = delete;
  PolicyServer& operator=(const PolicyServer&) = delete;

  /// The bound port (the chosen one when the config asked for 0).
  [[nodiscard]] unsigned short port() const;
  /// The frame limit in force (the policy's observation size when the config asked for 0).
  [[nodiscard]] std::size_t max_frame_bytes() const;
  /// Serves until stop(); returns once every connection is closed and every thread joined.
  void run();
  /// Asks run() to return: stops accepting, closes connections with 1001 (going away).
  /// Thread-safe; callable before or during run().
  void stop();
  /// Makes SIGINT and SIGTERM call stop() while run() is serving.
  void stop_on_signals();
  /// Counters so far (thread-safe).
  [[nodiscard]] ServerStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tandem::serve
