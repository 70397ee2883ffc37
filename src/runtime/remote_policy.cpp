#include "tandem/runtime/remote_policy.hpp"

#include <fmt/format.h>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <chrono>
#include <cmath>
#include <regex>

#include "tandem/core/error.hpp"
#include "tandem/runtime/local_policy.hpp"

namespace tandem {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

// A synchronous-looking client built on async operations, so that every step has a deadline.
struct RemotePolicy::Connection {
  net::io_context io;
  websocket::stream<beast::tcp_stream> ws{io};
  std::chrono::steady_clock::duration timeout;
  std::string url;

  // runs the io context until `done`, or fails the connection at the deadline
  void wait(bool& done, const beast::error_code& ec, const char* what) {
    io.restart();
    io.run_for(timeout);
    if (!done) {
      beast::get_lowest_layer(ws).close();
      io.restart();
      io.run();
      throw Error(
          fmt::format("remote policy {}: no answer within the timeout while {}", url, what));
    }
    if (ec) throw Error(fmt::format("remote policy {}: {} failed: {}", url, what, ec.message()));
  }

  // one whole message; `text` tells whether the server sent a text (error) frame
  std::string read(bool& text, const char* what) {
    beast::flat_buffer buffer;
    bool done = false;
    beast::error_code ec;
    ws.async_read(buffer, [&](beast::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    wait(done, ec, what);
    text = ws.got_text();
    return beast::buffers_to_string(buffer.data());
  }

  void write(const std::string& bytes) {
    bool done = false;
    beast::error_code ec;
    ws.binary(true);
    ws.async_write(net::buffer(bytes), [&](beast::error_code e, std::size_t) {
      ec = e;
      done = true;
    });
    wait(done, ec, "sending the observation");
  }
};

RemotePolicy::RemotePolicy(const std::string& url, double timeout_s, const std::string& api_key)
    : connection_(std::make_unique<Connection>()) {
  static const std::regex pattern(R"(^ws://([^:/]+)(?::(\d+))?(/.*)?$)");
  std::smatch m;
  if (!std::regex_match(url, m, pattern)) {
    throw ConfigError(fmt::format("--remote \"{}\" is not a ws://host:port[/path] URL", url));
  }
  if (!(timeout_s > 0.0))
    throw ConfigError(fmt::format("remote policy: timeout must be positive, got {}", timeout_s));
  Connection& c = *connection_;
  c.url = url;
  c.timeout = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(timeout_s));
  const std::string host = m[1].str();
  const std::string port = m[2].matched ? m[2].str() : "8000";
  const std::string path = m[3].matched ? m[3].str() : "/";
  beast::error_code ec;
  tcp::resolver resolver(c.io);
  const auto endpoints = resolver.resolve(host, port, ec);
  if (ec)
    throw Error(fmt::format("remote policy {}: cannot resolve {}: {}", url, host, ec.message()));
  bool done = false;
  beast::get_lowest_layer(c.ws).async_connect(endpoints,
                                              [&](beast::error_code e, const tcp::endpoint&) {
                                                ec = e;
                                                done = true;
                                              });
  c.wait(done, ec, "connecting");
  done = false;
  if (!api_key.empty()) {
    // what openpi's WebsocketClientPolicy(..., api_key=...) sends
    c.ws.set_option(websocket::stream_base::decorator([api_key](websocket::request_type& r) {
      r.set(beast::http::field::authorization, "Api-Key " + api_key);
    }));
  }
  websocket::response_type response;
  c.ws.async_handshake(response, host + ":" + port, path, [&](beast::error_code e) {
    ec = e;
    done = true;
  });
  try {
    c.wait(done, ec, "opening the websocket");
  } catch (const Error&) {
    if (response.result_int() == 0) throw;
    throw Error(fmt::format("remote policy {}: the server refused the connection (HTTP {}): {}",
                            url, response.result_int(), response.body()));
  }
  // a server's replies are a chunk of targets: far below this
  c.ws.read_message_max(64u << 20);
  // masking happens in this buffer: one write per 256 KiB rather than per 4 KiB
  c.ws.write_buffer_bytes(256 * 1024);
  bool text = false;
  const std::string frame = c.read(text, "reading the metadata");
  try {
    metadata_ = nlohmann::json::from_msgpack(frame);
  } catch (const nlohmann::json::exception& e) {
    throw ProtocolError(fmt::format("remote policy {}: the metadata frame is not plain msgpack: {}",
                                    url, e.what()));
  }
  schema_ = wire::ObservationSchema::from_metadata(metadata_);
  window_.obs_horizon = schema_.obs_horizon();
  window_.state_keys = schema_.state_keys();
  if (metadata_.contains("policy_rate_hz")) {
    const nlohmann::json& rate = metadata_["policy_rate_hz"];
    if (!rate.is_number() || !(rate.get<double>() > 0.0) || !std::isfinite(rate.get<double>())) {
      throw ProtocolError(
          fmt::format("remote policy {}: metadata policy_rate_hz must be a positive number, got {}",
                      url, rate.dump()));
    }
    window_.policy_rate_hz = rate.get<double>();
  }
  for (const wire::Field& f : schema_.fields()) {
    if (f.input != "state" && f.input != "prompt" && f.input != "eef_quat")
      window_.image_keys.push_back(f.input);
  }
  if (!metadata_.contains("action_horizon") || !metadata_["action_horizon"].is_number_integer())
    throw ProtocolError(fmt::format("remote policy {}: metadata has no action_horizon", url));
}

RemotePolicy::~RemotePolicy() {
  // a polite close (1000) when the server still listens, but never a wait past one second
  Connection& c = *connection_;
  if (c.ws.is_open()) {
    c.ws.async_close(websocket::close_code::normal, [](beast::error_code) {});
    c.io.restart();
    c.io.run_for(std::chrono::seconds(1));
  }
  beast::error_code ignored;
  beast::get_lowest_layer(c.ws).socket().close(ignored);
}

int RemotePolicy::horizon() const { return metadata_["action_horizon"].get<int>(); }

std::vector<std::string> RemotePolicy::cameras() const { return camera_names(window_.image_keys); }

ChunkDecision RemotePolicy::decide(const std::deque<ObservationFrame>& history, Rng& /*rng*/) {
  const PolicyObservation obs = policy_observation(history, window_);
  wire::MessageWriter writer;
  schema_.encode(obs, "", writer);
  connection_->write(writer.bytes());
  bool text = false;
  const std::string frame = connection_->read(text, "waiting for the actions");
  if (text) throw Error(fmt::format("remote policy {}: server error: {}", connection_->url, frame));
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
        connection_->url, horizon(), kStateDim, actions ? ", got " + actions->shape_text() : ""));
  }
  const std::vector<double> values = actions->to_doubles("actions");
  ChunkDecision d;
  d.chunk = Eigen::Map<const ActionChunk>(values.data(), horizon(), kStateDim);
  if (!d.chunk.allFinite())
    throw ProtocolError(
        fmt::format("remote policy {}: the actions hold NaN/Inf", connection_->url));
  const auto number = [&](const char* key, double fallback) {
    const auto f = reply.find(key);
    if (f == reply.end()) return fallback;
    if (const auto* x = std::get_if<double>(&f->second)) return *x;
    if (const auto* n = std::get_if<std::int64_t>(&f->second)) return static_cast<double>(*n);
    return fallback;
  };
  d.reward = number("tandem/reward", -1.0);
  const double basin = number("tandem/active_basin", -1.0);
  d.active_basin = basin >= 0.0 && basin < 1e6 ? static_cast<int>(basin) : -1;
  d.pull_weight = number("tandem/pull_weight", 0.0);
  last_infer_ms_ = number("policy_timing/infer_ms", -1.0);
  return d;
}

}  // namespace tandem
