#pragma once
// `tandem serve`: the openpi websocket policy protocol (SPEC §10) on Boost.Beast. Each connection
// gets the metadata frame, then one reply per observation frame; every connection has its own
// Session; inference runs on one worker thread, so requests from several clients are serialised.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "tandem/serve/served_policy.hpp"

namespace tandem::serve {

/// Network settings.
struct ServerConfig {
  std::string host = "127.0.0.1";
  unsigned short port = 8000;                   ///< 0: any free port (see PolicyServer::port())
  std::size_t max_frame_bytes = 64u << 20;      ///< larger observation frames are refused
  double request_timeout_s = 10.0;              ///< a started frame must arrive within this
  double idle_timeout_s = 300.0;                ///< silent connections close (pinged at half)
  int io_threads = 2;                           ///< threads for network I/O (inference has its own)
  std::function<void(const std::string&)> log;  ///< one line per event; none: silent
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// Counters since start.
struct ServerStats {
  std::uint64_t connections = 0;  ///< websocket connections accepted
  std::uint64_t requests = 0;     ///< replies sent
  std::uint64_t errors = 0;       ///< connections closed with 1011 after an error frame
};

/// A websocket server for one ServedPolicy:
///
///   PolicyServer server(served, ServerConfig{});   // binds and listens
///   server.stop_on_signals();                       // SIGINT / SIGTERM end run()
///   server.run();
class PolicyServer {
 public:
  /// Binds host:port; throws Error when the address is unusable (e.g. the port is taken).
  PolicyServer(std::shared_ptr<const ServedPolicy> policy, ServerConfig config);
  /// Stops and joins every thread.
  ~PolicyServer();
  PolicyServer(const PolicyServer&) = delete;
  PolicyServer& operator=(const PolicyServer&) = delete;

  /// The bound port (the chosen one when the config asked for 0).
  [[nodiscard]] unsigned short port() const;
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
