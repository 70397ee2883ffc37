#pragma once
// A client of any openpi-protocol websocket server: connect, read the metadata frame, then one
// reply frame per observation frame, every step with a deadline. RemotePolicy builds tandem's
// observations on it; `tandem proxy` forwards its clients' frames through it unchanged.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "tandem/core/error.hpp"

namespace tandem {

/// An openpi server answered a request with an error (text) frame.
class ServerError : public Error {
 public:
  ServerError(const std::string& url, std::string text)
      : Error("policy server " + url + ": server error: " + text), text_(std::move(text)) {}
  /// The server's message as it came (openpi's Python server sends its traceback).
  [[nodiscard]] const std::string& text() const { return text_; }

 private:
  std::string text_;
};

/// One websocket connection to a policy server:
///
///   OpenpiClient server("ws://127.0.0.1:8000");
///   std::string reply = server.infer(observation_frame);   // msgpack in, msgpack out
class OpenpiClient {
 public:
  /// Connects to ws://host:port[/path] (sending `Authorization: Api-Key <api_key>` when one is
  /// given) and reads the metadata frame. Throws ConfigError for a malformed URL, Error when the
  /// server cannot be reached within `timeout_s` or refuses the connection (e.g. HTTP 401 for a
  /// wrong key), ProtocolError when the metadata frame is not plain msgpack.
  explicit OpenpiClient(const std::string& url, double timeout_s = 10.0,
                        const std::string& api_key = {});
  /// Closes politely (1000), waiting at most one second for the server.
  ~OpenpiClient();
  OpenpiClient(const OpenpiClient&) = delete;
  OpenpiClient& operator=(const OpenpiClient&) = delete;

  /// Sends one observation frame and returns the server's reply frame. Throws ServerError with
  /// the server's message when it answers with an error (text) frame, Error on a timeout.
  [[nodiscard]] std::string infer(const std::string& frame);
  /// The server's metadata frame, decoded.
  [[nodiscard]] const nlohmann::json& metadata() const { return metadata_; }
  /// The URL connected to.
  [[nodiscard]] const std::string& url() const;

 private:
  struct Connection;
  std::unique_ptr<Connection> connection_;
  nlohmann::json metadata_;
};

}  // namespace tandem
