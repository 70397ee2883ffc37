#pragma once
// What a PolicyServer serves: the metadata frame and, for each connection, something that turns
// observation frames into reply frames. A tandem policy (ServedPolicy) and a proxy in front of
// another openpi server (BestOfNProxy) are the two endpoints; the server around them (limits,
// API key, queue, time-outs) is the same.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>

#include "tandem/policy/forward_batch.hpp"
#include "tandem/wire/msgpack_numpy.hpp"

namespace tandem::serve {

/// One connection's requests, answered one at a time. It is destroyed on a thread of the
/// server's own once its connection has closed (unless 64 are already waiting to end), so its
/// destructor may wait briefly (as the proxy's does for its upstream) without holding up the
/// network thread.
class RequestHandler {
 public:
  virtual ~RequestHandler() = default;
  /// The reply frame to one observation: `frame` as received, `observation` decoded from it
  /// within the endpoint's decode_limits(). With a seat of a ForwardBatch, network calls join
  /// the batch. Throws Error with a message for the client.
  [[nodiscard]] virtual std::string reply(const wire::Message& observation,
                                          std::span<const std::uint8_t> frame,
                                          ForwardBatch::Seat seat) = 0;
};

/// The shared, read-only part of what a server offers.
class Endpoint {
 public:
  virtual ~Endpoint() = default;
  /// The metadata frame every connection receives first.
  [[nodiscard]] virtual nlohmann::json metadata() const = 0;
  /// The frame limit when the server's config leaves it at 0.
  [[nodiscard]] virtual std::size_t frame_bytes() const = 0;
  /// What decoding an observation frame may build.
  [[nodiscard]] virtual wire::DecodeLimits decode_limits() const = 0;
  /// The policy whose network calls a batch of requests shares; none: one request at a time.
  [[nodiscard]] virtual const Policy* batch_policy() const { return nullptr; }
  /// A handler for a new connection (called on the network thread: it must not block).
  [[nodiscard]] virtual std::unique_ptr<RequestHandler> open() const = 0;
};

}  // namespace tandem::serve
