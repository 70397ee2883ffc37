#include "tandem/runtime/openpi_client.hpp"

#include <fmt/format.h>

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <chrono>
#include <regex>

#include "tandem/core/error.hpp"
#include "tandem/wire/msgpack_numpy.hpp"

namespace tandem {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

// A synchronous-looking client built on async operations, so that every step has a deadline.
struct OpenpiClient::Connection {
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
          fmt::format("policy server {}: no answer within the timeout while {}", url, what));
    }
    if (ec) throw Error(fmt::format("policy server {}: {} failed: {}", url, what, ec.message()));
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

OpenpiClient::OpenpiClient(const std::string& url, double timeout_s, const std::string& api_key)
    : connection_(std::make_unique<Connection>()) {
  static const std::regex pattern(R"(^ws://([^:/]+)(?::(\d+))?(/.*)?$)");
  std::smatch m;
  if (!std::regex_match(url, m, pattern)) {
    throw ConfigError(fmt::format("\"{}\" is not a ws://host:port[/path] URL", url));
  }
  if (!(timeout_s > 0.0))
    throw ConfigError(fmt::format("policy server: timeout must be positive, got {}", timeout_s));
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
    throw Error(fmt::format("policy server {}: cannot resolve {}: {}", url, host, ec.message()));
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
    throw Error(fmt::format("policy server {}: the server refused the connection (HTTP {}): {}",
                            url, response.result_int(), response.body()));
  }
  // a server's replies are a chunk of targets: far below this
  c.ws.read_message_max(64u << 20);
  // masking happens in this buffer: one write per 256 KiB rather than per 4 KiB
  c.ws.write_buffer_bytes(256 * 1024);
  bool text = false;
  const std::string frame = c.read(text, "reading the metadata");
  try {
    // bounded first: nlohmann's reader recurses once per nesting level, without a limit
    wire::check_limits(std::span(reinterpret_cast<const std::uint8_t*>(frame.data()), frame.size()),
                       {});
  } catch (const ProtocolError& e) {
    throw ProtocolError(fmt::format("policy server {}: the metadata frame: {}", url, e.what()));
  }
  try {
    metadata_ = nlohmann::json::from_msgpack(frame);
  } catch (const nlohmann::json::exception& e) {
    throw ProtocolError(fmt::format("policy server {}: the metadata frame is not plain msgpack: {}",
                                    url, e.what()));
  }
}

OpenpiClient::~OpenpiClient() {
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

std::string OpenpiClient::infer(const std::string& frame) {
  connection_->write(frame);
  bool text = false;
  std::string reply = connection_->read(text, "waiting for the reply");
  if (text) throw ServerError(connection_->url, std::move(reply));
  return reply;
}

const std::string& OpenpiClient::url() const { return connection_->url; }

}  // namespace tandem
