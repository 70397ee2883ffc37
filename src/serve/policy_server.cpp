#include "tandem/serve/policy_server.hpp"

#include <fmt/format.h>

#include <atomic>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <list>
#include <mutex>
#include <optional>
#include <thread>

#include "tandem/core/error.hpp"
#include "tandem/serve/inference_queue.hpp"

namespace tandem::serve {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

void ServerConfig::validate() const {
  if (max_frame_bytes != 0 && max_frame_bytes < 1024) {
    throw ConfigError(
        fmt::format("serve: max_frame_bytes must be 0 (the policy's size) or at least 1024, got {}",
                    max_frame_bytes));
  }
  if (!(request_timeout_s > 0.0)) {
    throw ConfigError(
        fmt::format("serve: request_timeout_s must be positive, got {}", request_timeout_s));
  }
  if (!(idle_timeout_s > 0.0))
    throw ConfigError(
        fmt::format("serve: idle_timeout_s must be positive, got {}", idle_timeout_s));
  if (io_threads < 1)
    throw ConfigError(fmt::format("serve: io_threads must be >= 1, got {}", io_threads));
  if (max_connections < 1) {
    throw ConfigError(fmt::format("serve: max_connections must be >= 1, got {}", max_connections));
  }
  if (max_queue < 1)
    throw ConfigError(fmt::format("serve: max_queue must be >= 1, got {}", max_queue));
  if (!(max_staleness_ms >= 0.0) || !std::isfinite(max_staleness_ms)) {
    throw ConfigError(fmt::format("serve: max_staleness_ms must be 0 (off) or positive, got {}",
                                  max_staleness_ms));
  }
  for (const char c : api_key) {
    if (c <= ' ' || c == 127) {
      throw ConfigError(
          "serve: the API key must be printable ASCII without spaces (it travels in an HTTP "
          "header)");
    }
  }
}

namespace {

// per read: large enough that a frame with two 224 x 224 images arrives in one or two reads, small
// enough that the size limit is checked long before memory matters
constexpr std::size_t kReadChunk = 1 << 20;

std::chrono::steady_clock::duration seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(s));
}

// compares in time that depends on the expected key's length only, not on where they differ
bool same_key(std::string_view given, std::string_view expected) {
  unsigned diff = given.size() == expected.size() ? 0u : 1u;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const char g = i < given.size() ? given[i] : '\0';
    diff |= static_cast<unsigned char>(g ^ expected[i]);
  }
  return diff == 0;
}

// `text` made fit for a websocket text frame, which must be valid UTF-8: bytes that are not are
// replaced by U+FFFD, and a message is cut at kMaxErrorBytes
std::string client_text(const std::string& text) {
  constexpr std::size_t kMaxErrorBytes = 2048;
  const nlohmann::json quoted =
      text.size() > kMaxErrorBytes ? text.substr(0, kMaxErrorBytes) + "..." : text;
  return nlohmann::json::parse(
             quoted.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace))
      .get<std::string>();
}

double unix_time_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Handlers of closed connections end on a thread of their own: ending one may take time (the
// proxy's closes its upstream connection politely, waiting up to a second), which must not hold
// up the io thread and every connection it serves. At most kMaxWaiting wait to end; it drains
// them when it ends.
class HandlerRetirer {
 public:
  HandlerRetirer() : thread_([this] { loop(); }) {}
  ~HandlerRetirer() {
    {
      const std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    ready_.notify_one();
    thread_.join();
  }
  HandlerRetirer(const HandlerRetirer&) = delete;
  HandlerRetirer& operator=(const HandlerRetirer&) = delete;

  void retire(std::unique_ptr<RequestHandler> handler) {
    if (!handler) return;
    {
      const std::lock_guard lock(mutex_);
      if (handlers_.size() < kMaxWaiting) {
        handlers_.push_back(std::move(handler));
      }
    }
    ready_.notify_one();
    // beyond the bound (clients leave faster than their handlers end) the caller ends it: what
    // waits here holds sockets and memory, and the caller's wait slows the leaving
    handler.reset();
  }

 private:
  void loop() {
    for (;;) {
      std::unique_ptr<RequestHandler> handler;
      {
        std::unique_lock lock(mutex_);
        ready_.wait(lock, [this] { return stopping_ || !handlers_.empty(); });
        if (handlers_.empty()) return;
        handler = std::move(handlers_.front());
        handlers_.pop_front();
      }
      handler.reset();
    }
  }

  static constexpr std::size_t kMaxWaiting = 64;
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::unique_ptr<RequestHandler>> handlers_;
  bool stopping_ = false;
  std::thread thread_;  // last: it starts once the rest is made
};

struct Shared {
  Shared(std::shared_ptr<const Endpoint> e, ServerConfig c)
      : endpoint(std::move(e)),
        config(std::move(c)),
        limits(endpoint->decode_limits()),
        inference(static_cast<std::size_t>(config.max_queue), endpoint->batch_policy(),
                  {.max_batch = endpoint->batch_policy() ? config.max_batch : 1,
                   .window_ms = config.batch_window_ms,
                   .senders = [this] { return static_cast<std::size_t>(std::max(open.load(), 0)); },
                   .workers = config.inference_threads}) {
    if (config.max_frame_bytes == 0) config.max_frame_bytes = endpoint->frame_bytes();
    // the observation time is read too, when the staleness check is on
    if (config.max_staleness_ms > 0.0) {
      limits.keep_key = [keep = limits.keep_key](const std::string& key) {
        return key == kObservationTimeKey || keep(key);
      };
    }
  }

  std::shared_ptr<const Endpoint> endpoint;
  ServerConfig config;
  wire::DecodeLimits limits;
  std::string metadata;  // the packed metadata frame
  std::atomic<std::uint64_t> connections{0}, requests{0}, errors{0}, refused{0};
  std::atomic<int> open{0};  // websocket sessions now
  std::atomic<bool> stopping{false};
  // between the two: it ends the handlers of connections the queue's jobs still hold, and before
  // the endpoint they may refer to
  HandlerRetirer retirer;
  InferenceQueue inference;

  void log(const std::string& line) const {
    if (config.log) config.log(line);
  }

  // an exception that is not a tandem::Error (LibTorch's carry a C++ backtrace, an allocation
  // may fail): the log gets it, the client only this returned text
  std::string internal_error(const std::string& peer, const std::exception& e) const {
    log(fmt::format("connection from {}: internal error: {}", peer, e.what()));
    return "internal error in the policy server (details are in the server's log)";
  }

  // throws ProtocolError for an observation measured too long ago (or, by unsynchronised
  // clocks, too far ahead)
  void check_staleness(const wire::Message& message) const {
    if (config.max_staleness_ms <= 0.0) return;
    const auto it = message.find(kObservationTimeKey);
    if (it == message.end()) return;
    const double* t = std::get_if<double>(&it->second);
    const std::int64_t* n = std::get_if<std::int64_t>(&it->second);
    if (!t && !n) {
      throw ProtocolError(fmt::format("\"{}\" must be a number: seconds since the Unix epoch",
                                      kObservationTimeKey));
    }
    const double age_ms = 1000.0 * (unix_time_s() - (t ? *t : static_cast<double>(*n)));
    if (!std::isfinite(age_ms) || std::abs(age_ms) > config.max_staleness_ms) {
      throw ProtocolError(fmt::format(
          "stale observation: measured {:.0f} ms {} the server's clock, the limit is {:.0f} ms "
          "(--max-staleness-ms; are the clocks synchronised?)",
          std::abs(age_ms), age_ms >= 0 ? "before" : "ahead of", config.max_staleness_ms));
    }
  }
};

// One TCP connection: an HTTP request (a websocket upgrade or GET /healthz), then the openpi
// request/reply loop. Every handler runs on the connection's strand, reached through stream_'s
// executor: after the upgrade moves stream_ into ws_, Beast leaves the moved-from stream with
// the same executor.
class Connection : public std::enable_shared_from_this<Connection> {
 public:
  Connection(tcp::socket socket, Shared& shared)
      : shared_(shared), stream_(std::move(socket)), timer_(stream_.get_executor()) {
    beast::error_code ec;
    const tcp::endpoint peer = stream_.socket().remote_endpoint(ec);
    peer_ = ec ? std::string("?") : fmt::format("{}:{}", peer.address().to_string(), peer.port());
  }

  ~Connection() {
    shared_.retirer.retire(std::move(handler_));
    if (!counted_) return;
    --shared_.open;
    shared_.inference.senders_changed();  // one client fewer may end a batch window
  }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void start() {
    net::dispatch(stream_.get_executor(), [self = shared_from_this()] { self->read_http(); });
  }

  // closes with 1001 (going away) from any thread
  void shut_down() {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      if (!self->ws_) {
        beast::error_code ignored;
        self->stream_.socket().close(ignored);
        return;
      }
      if (self->closing_) return;
      self->closing_ = true;
      self->disarm_timer();
      self->ws_->async_close(websocket::close_code::going_away, [self](beast::error_code) {});
    });
  }

 private:
  void read_http() {
    stream_.expires_after(seconds(shared_.config.request_timeout_s));
    parser_.emplace();
    parser_->header_limit(16 * 1024);
    parser_->body_limit(16 * 1024);
    http::async_read(
        stream_, buffer_, *parser_,
        [self = shared_from_this()](beast::error_code ec, std::size_t) { self->on_http(ec); });
  }

  void on_http(beast::error_code ec) {
    if (ec) return;  // not HTTP, or gone: nothing to answer
    http::request<http::string_body> request = parser_->release();
    if (websocket::is_upgrade(request)) {
      if (!shared_.config.api_key.empty()) {
        const auto header = request.find(http::field::authorization);
        const std::string_view given =
            header == request.end()
                ? std::string_view()
                : std::string_view(header->value().data(), header->value().size());
        constexpr std::string_view scheme = "Api-Key ";
        const bool ok =
            given.substr(0, scheme.size()) == scheme &&
            same_key(given.substr(std::min(given.size(), scheme.size())), shared_.config.api_key);
        if (!ok) {
          refuse(request, http::status::unauthorized,
                 header == request.end() ? "no API key" : "wrong API key",
                 "tandem serve needs an API key: send the header Authorization: Api-Key <key> "
                 "(openpi: WebsocketClientPolicy(..., api_key=KEY))\n");
          return;
        }
      }
      // counted from the upgrade on, so that the cap holds while handshakes are in flight
      if (++shared_.open > shared_.config.max_connections) {
        --shared_.open;
        refuse(request, http::status::service_unavailable, "full",
               fmt::format("tandem serve is at its limit of {} connections "
                           "(--max-connections); retry later\n",
                           shared_.config.max_connections));
        return;
      }
      counted_ = true;
      stream_.expires_never();
      ws_.emplace(std::move(stream_));
      websocket::stream_base::timeout timeouts;
      timeouts.handshake_timeout = seconds(shared_.config.request_timeout_s);
      timeouts.idle_timeout = seconds(shared_.config.idle_timeout_s);
      timeouts.keep_alive_pings = true;
      ws_->set_option(timeouts);
      ws_->set_option(websocket::stream_base::decorator([](websocket::response_type& r) {
        r.set(http::field::server, "tandem/" TANDEM_VERSION);
      }));
      // tandem enforces max_frame_bytes itself while reading, so that the client gets an error
      // frame; Beast's own limit would refuse at the frame header with a bare 1009
      ws_->read_message_max(0);
      ws_->async_accept(request,
                        [self = shared_from_this()](beast::error_code e) { self->on_accept(e); });
      return;
    }
    if (request.target() == "/healthz") {
      respond(request, http::status::ok, "OK\n");
    } else {
      respond(request, http::status::upgrade_required,
              "tandem serve speaks the openpi websocket protocol; GET /healthz checks health\n");
    }
  }

  void refuse(const http::request<http::string_body>& request, http::status status, const char* why,
              const std::string& body) {
    ++shared_.refused;
    shared_.log(fmt::format("connection from {} refused ({}): {}", peer_,
                            static_cast<unsigned>(status), why));
    respond(request, status, body);
  }

  // a plain HTTP answer, then the connection ends
  void respond(const http::request<http::string_body>& request, http::status status,
               std::string body) {
    auto response = std::make_shared<http::response<http::string_body>>();
    response->version(request.version());
    response->set(http::field::server, "tandem/" TANDEM_VERSION);
    response->set(http::field::content_type, "text/plain");
    response->result(status);
    response->body() = std::move(body);
    response->keep_alive(false);
    response->prepare_payload();
    stream_.expires_after(seconds(shared_.config.request_timeout_s));
    http::async_write(stream_, *response,
                      [self = shared_from_this(), response](beast::error_code, std::size_t) {
                        beast::error_code ignored;
                        self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
                      });
  }

  void on_accept(beast::error_code ec) {
    if (ec) return;
    if (shared_.stopping) {
      shut_down();
      return;
    }
    ++shared_.connections;
    shared_.log(fmt::format("connection from {} opened", peer_));
    try {
      handler_ = shared_.endpoint->open();
    } catch (const std::exception& e) {
      // e.g. out of memory: this client is refused, and nothing leaves the io thread's run
      fail(shared_.internal_error(peer_, e));
      return;
    }
    ws_->binary(true);
    ws_->async_write(net::buffer(shared_.metadata),
                     [self = shared_from_this()](beast::error_code e, std::size_t) {
                       if (!e) self->read_next();
                     });
  }

  void read_next() {
    if (closing_) return;
    frame_.clear();
    frame_started_ = false;
    // the idle time-out: no observation within idle_timeout_s closes the connection, whether or
    // not the peer answers pings (the stall timer replaces it once a frame starts)
    arm_timer(shared_.config.idle_timeout_s, &Connection::on_idle);
    read_some();
  }

  // one timer serves the idle and the stall time-out; a handler that fires after the timer was
  // re-armed or disarmed is stale (cancel() cannot recall one that is already queued)
  void arm_timer(double s, void (Connection::*on_expiry)()) {
    const std::uint64_t armed = ++timer_armed_;
    timer_.expires_after(seconds(s));
    timer_.async_wait([self = shared_from_this(), armed, on_expiry](beast::error_code e) {
      if (!e && armed == self->timer_armed_) ((*self).*on_expiry)();
    });
  }
  void disarm_timer() {
    ++timer_armed_;
    timer_.cancel();
  }

  void on_idle() {
    if (closing_) return;
    closing_ = true;
    shared_.log(fmt::format("connection from {}: no request for {} s, closing", peer_,
                            shared_.config.idle_timeout_s));
    ws_->async_close(websocket::close_reason(websocket::close_code::normal, "idle"),
                     [self = shared_from_this()](beast::error_code) {});
  }

  void read_some() {
    // never more than one byte past the limit, so a large frame costs at most the limit
    const std::size_t room = shared_.config.max_frame_bytes + 1 -
                             std::min(frame_.size(), shared_.config.max_frame_bytes);
    ws_->async_read_some(
        frame_, std::min(kReadChunk, room),
        [self = shared_from_this()](beast::error_code ec, std::size_t) { self->on_read(ec); });
  }

  void on_read(beast::error_code ec) {
    if (ec) {
      disarm_timer();
      if (!closing_) {
        shared_.log(fmt::format("connection from {} closed ({})", peer_,
                                ec == websocket::error::closed ? "by the client" : ec.message()));
      }
      closing_ = true;
      return;
    }
    if (closing_) return;
    if (ws_->got_text()) {
      fail("tandem serve expects binary msgpack frames (openpi protocol), got a text frame");
      return;
    }
    if (frame_.size() > shared_.config.max_frame_bytes) {
      fail(
          fmt::format("frame too large: more than the limit of {} bytes (tandem serve "
                      "--max-frame-mb)",
                      shared_.config.max_frame_bytes));
      return;
    }
    if (!ws_->is_message_done()) {
      if (!frame_started_) {
        frame_started_ = true;
        arm_timer(shared_.config.request_timeout_s, &Connection::on_stall);
        // a frame longer than one read gets the limit's room at once: the buffer never grows by
        // copying (which holds old and new at the same time); untouched pages cost no memory
        frame_.reserve(shared_.config.max_frame_bytes + 1);
      }
      read_some();
      return;
    }
    disarm_timer();
    infer();
  }

  void on_stall() {
    if (closing_ || !frame_started_) return;
    fail(fmt::format("request stalled: {} bytes of the frame arrived, the rest not within {} s",
                     frame_.size(), shared_.config.request_timeout_s));
  }

  void infer() {
    // the frame's buffer goes to the worker; the next read starts in a fresh one
    auto frame = std::make_shared<beast::flat_buffer>(std::move(frame_));
    frame_ = beast::flat_buffer();
    const bool queued =
        shared_.inference.post([self = shared_from_this(), frame](ForwardBatch::Seat seat) {
          std::string reply, error;
          try {
            const std::span<const std::uint8_t> bytes(
                static_cast<const std::uint8_t*>(frame->data().data()), frame->size());
            const wire::Message message = wire::decode_message(bytes, self->shared_.limits);
            self->shared_.check_staleness(message);
            reply = self->handler_->reply(message, bytes, std::move(seat));
          } catch (const Error& e) {
            error = e.what();
          } catch (const std::exception& e) {
            error = self->shared_.internal_error(self->peer_, e);
          }
          net::post(self->stream_.get_executor(),
                    [self, reply = std::move(reply), error = std::move(error)]() mutable {
                      self->on_inferred(std::move(reply), error);
                    });
        });
    if (!queued) {
      fail(fmt::format("server busy: {} requests are already waiting (--max-queue); retry later",
                       shared_.config.max_queue),
           websocket::close_code::try_again_later);
    }
  }

  void on_inferred(std::string reply, const std::string& error) {
    if (closing_) return;
    if (!error.empty()) {
      fail(error);
      return;
    }
    reply_ = std::move(reply);
    ws_->binary(true);
    ws_->async_write(net::buffer(reply_),
                     [self = shared_from_this()](beast::error_code ec, std::size_t) {
                       if (ec) return;
                       ++self->shared_.requests;
                       self->read_next();
                     });
  }

  // openpi's error contract: a text frame naming the problem, then close code 1011
  void fail(const std::string& error,
            websocket::close_code code = websocket::close_code::internal_error) {
    if (closing_) return;
    closing_ = true;
    disarm_timer();
    ++shared_.errors;
    // errors quote the client's own keys and dtypes, whatever bytes those were
    const std::string message = client_text(error);
    shared_.log(fmt::format("connection from {}: {}", peer_, message));
    reply_ = message;
    ws_->text(true);
    ws_->async_write(
        net::buffer(reply_), [self = shared_from_this(), code](beast::error_code ec, std::size_t) {
          if (ec) return;
          self->ws_->async_close(
              websocket::close_reason(code, code == websocket::close_code::internal_error
                                                ? "Internal server error. Error included in "
                                                  "previous frame."
                                                : "Busy. Retry later."),
              [self](beast::error_code) {});
        });
  }

  Shared& shared_;
  beast::tcp_stream stream_;
  std::optional<websocket::stream<beast::tcp_stream>> ws_;
  net::steady_timer timer_;
  std::uint64_t timer_armed_ = 0;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  beast::flat_buffer frame_;
  std::string reply_;
  std::unique_ptr<RequestHandler> handler_;
  std::string peer_;
  bool frame_started_ = false;
  bool closing_ = false;
  bool counted_ = false;  // holds one of max_connections
};

std::string pack_metadata(const nlohmann::json& metadata) {
  wire::MessageWriter w;
  w.json(metadata);
  return w.bytes();
}

}  // namespace

struct PolicyServer::Impl {
  // declared before the io context, so destroyed after it: the handlers it still holds at the
  // end own connections, which count themselves out of `shared` when they go
  Shared shared;
  net::io_context io;
  // the acceptor, its retry, the shutdown and the drain on one strand: with several io threads
  // their handlers never run at the same time
  net::strand<net::io_context::executor_type> listening{io.get_executor()};
  tcp::acceptor acceptor{listening};
  net::signal_set signals{io};
  net::steady_timer drain{listening};
  net::steady_timer accept_retry{listening};
  std::mutex connections_mutex;
  std::list<std::weak_ptr<Connection>> connections;
  std::atomic<bool> running{false};

  Impl(std::shared_ptr<const Endpoint> endpoint, ServerConfig config)
      : shared(std::move(endpoint), std::move(config)) {}
  // the inference workers post replies to the io context: they end before it does, and jobs
  // still waiting for a worker are dropped instead of run for clients that are gone
  ~Impl() { shared.inference.shut_down(); }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  void accept() {
    acceptor.async_accept(net::make_strand(io), [this](beast::error_code ec, tcp::socket socket) {
      if (ec == net::error::operation_aborted || shared.stopping) return;  // closed by stop()
      if (ec) {
        // e.g. out of file descriptors: the connections open now still run, and new ones are
        // accepted again once some close
        shared.log(fmt::format("accept failed: {}; accepting again in 100 ms", ec.message()));
        accept_retry.expires_after(std::chrono::milliseconds(100));
        accept_retry.async_wait([this](beast::error_code wait) {
          if (!wait && !shared.stopping) accept();
        });
        return;
      }
      std::shared_ptr<Connection> c;
      {
        std::lock_guard lock(connections_mutex);
        connections.remove_if([](const auto& w) { return w.expired(); });
        const std::size_t cap = 4 * static_cast<std::size_t>(shared.config.max_connections) + 16;
        if (connections.size() < cap) {
          c = std::make_shared<Connection>(std::move(socket), shared);
          connections.push_back(c);
        } else if (shared.refused++ % 100 == 0) {
          // one line per 100 sockets closed at once (the socket goes with this handler): a
          // flood of sockets must not flood the log as well
          shared.log(
              fmt::format("a TCP connection closed at once: {} are open, at most {} "
                          "(4 x --max-connections + 16); refused so far: {}",
                          connections.size(), cap, shared.refused.load()));
        }
      }
      if (c) c->start();
      accept();
    });
  }

  void stop() {
    if (shared.stopping.exchange(true)) return;
    net::post(listening, [this] {
      shared.inference.close();  // requests still waiting are for clients about to go
      beast::error_code ignored;
      acceptor.close(ignored);
      accept_retry.cancel();
      signals.cancel(ignored);
      {
        std::lock_guard lock(connections_mutex);
        for (const auto& w : connections) {
          if (auto c = w.lock()) c->shut_down();
        }
      }
      drain_until(std::chrono::steady_clock::now() + std::chrono::seconds(2));
    });
  }

  // run() returns once every connection is gone, or at `deadline` for peers that do not answer
  // the close handshake
  void drain_until(std::chrono::steady_clock::time_point deadline) {
    {
      std::lock_guard lock(connections_mutex);
      connections.remove_if([](const auto& w) { return w.expired(); });
      if (connections.empty()) return;
    }
    if (std::chrono::steady_clock::now() >= deadline) {
      io.stop();
      return;
    }
    drain.expires_after(std::chrono::milliseconds(20));
    drain.async_wait([this, deadline](beast::error_code ec) {
      if (!ec) drain_until(deadline);
    });
  }
};

PolicyServer::PolicyServer(std::shared_ptr<const Endpoint> endpoint, ServerConfig config) {
  if (!endpoint) throw ConfigError("serve: nothing to serve");
  config.validate();
  impl_ = std::make_unique<Impl>(std::move(endpoint), std::move(config));
  impl_->shared.metadata = pack_metadata(impl_->shared.endpoint->metadata());
  const ServerConfig& c = impl_->shared.config;
  beast::error_code ec;
  const net::ip::address address = net::ip::make_address(c.host, ec);
  if (ec) throw ConfigError(fmt::format("serve: --host \"{}\" is not an IP address", c.host));
  const tcp::endpoint listen_on(address, c.port);
  auto& a = impl_->acceptor;
  a.open(listen_on.protocol(), ec);
  if (!ec) a.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) a.bind(listen_on, ec);
  if (!ec) a.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    throw Error(fmt::format("serve: cannot listen on {}:{}: {}", c.host, c.port, ec.message()));
  }
  impl_->accept();
}

PolicyServer::~PolicyServer() {
  stop();
  if (!impl_->running) {
    // never ran: the posted shutdown still has to close the acceptor
    impl_->io.restart();
    impl_->io.run_for(std::chrono::seconds(1));
  }
}

unsigned short PolicyServer::port() const { return impl_->acceptor.local_endpoint().port(); }

std::size_t PolicyServer::max_frame_bytes() const { return impl_->shared.config.max_frame_bytes; }

void PolicyServer::run() {
  impl_->running = true;
  std::vector<std::thread> threads;
  for (int i = 1; i < impl_->shared.config.io_threads; ++i)
    threads.emplace_back([this] { impl_->io.run(); });
  impl_->io.run();
  for (std::thread& t : threads) t.join();
}

void PolicyServer::stop() { impl_->stop(); }

void PolicyServer::stop_on_signals() {
  impl_->signals.add(SIGINT);
  impl_->signals.add(SIGTERM);
  impl_->signals.async_wait([this](beast::error_code ec, int signal) {
    if (ec) return;
    impl_->shared.log(fmt::format("signal {}: stopping", signal));
    impl_->stop();
  });
}

ServerStats PolicyServer::stats() const {
  return {impl_->shared.connections, impl_->shared.requests, impl_->shared.errors,
          impl_->shared.refused, impl_->shared.inference.batched()};
}

}  // namespace tandem::serve
