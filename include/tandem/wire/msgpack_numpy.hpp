#pragma once
// openpi's msgpack-numpy wire encoding (SPEC §10): a message is one msgpack map; a numpy array is
// a map with *bin* keys __ndarray__, data, dtype, shape; a numpy scalar uses __npgeneric__.

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

namespace tandem::wire {

/// A numpy array as it travels: dtype string ("<f4", "<f8", "|u1", ...), shape, C-order bytes.
struct NdArray {
  std::string dtype;
  std::vector<std::int64_t> shape;
  std::vector<std::uint8_t> data;

  /// Product of the shape (1 for a 0-d array).
  [[nodiscard]] std::int64_t elements() const;
  /// The shape as text, e.g. "[2, 13]".
  [[nodiscard]] std::string shape_text() const;
  /// Little-endian float32 or float64 values as doubles; throws ProtocolError naming `key`
  /// for any other dtype.
  [[nodiscard]] std::vector<double> to_doubles(std::string_view key) const;
  /// A float64 array of `values` with `shape` (whose product must match).
  [[nodiscard]] static NdArray from_doubles(std::span<const double> values,
                                            std::vector<std::int64_t> shape);
  /// A float32 array of `values` with `shape`.
  [[nodiscard]] static NdArray from_floats(std::span<const float> values,
                                           std::vector<std::int64_t> shape);
};

/// One decoded value: nil, bool, integer, float, string, bytes or array.
using Value = std::variant<std::monostate, bool, std::int64_t, double, std::string,
                           std::vector<std::uint8_t>, NdArray>;

/// A decoded message. Nested maps are flattened with "/" (openpi's flat keys such as
/// "observation/state" and a nested {"observation": {"state": ...}} read the same).
using Message = std::map<std::string, Value>;

/// Bounds on what decoding accepts, so that a hostile frame cannot exhaust memory or the stack.
/// A scan that builds nothing checks the counts first; then numpy arrays are checked by
/// `check_array` before their data is copied, so what decoding allocates depends on the limits,
/// not on the frame.
struct DecodeLimits {
  std::size_t max_depth = 16;         ///< nesting of maps and lists
  std::size_t max_values = 1u << 16;  ///< msgpack values in the frame (maps, lists, keys, items)
  std::size_t max_list_items = 1u << 14;  ///< items of one plain list (numpy arrays are bytes)
  /// Bytes of one flattened key ("observation/state"): every key is stored, so without a bound
  /// a long key repeated over many nested entries would cost far more memory than its frame.
  std::size_t max_key_bytes = 1024;
  /// Keys whose values are copied out; the others are parsed and checked but kept as nil. None:
  /// every key.
  std::function<bool(const std::string& key)> keep_key;
  /// Called with each kept numpy array's key and header (dtype and shape, no data) before its
  /// data is copied; throws ProtocolError to refuse the frame.
  std::function<void(const std::string& key, const NdArray& header)> check_array;
};

/// The limits for an openpi observation frame, which holds a few numpy arrays and a prompt
/// (never long lists): 4096 values and lists of at most 1024 items, the rest as DecodeLimits{}.
[[nodiscard]] DecodeLimits observation_limits();

/// Scans a msgpack frame without building anything and throws ProtocolError when it goes beyond
/// the limits' depth, values, list items or key bytes: the check decode_message() makes first,
/// for frames another decoder unpacks.
void check_limits(std::span<const std::uint8_t> frame, const DecodeLimits& limits);

/// Decodes one frame; throws ProtocolError saying what is malformed (truncated or extra bytes,
/// a top level that is not a map, an array whose data does not match its dtype and shape, more
/// values than the limits allow, ...).
[[nodiscard]] Message decode_message(std::span<const std::uint8_t> frame,
                                     const DecodeLimits& limits = {});

/// The top-level entries of a message frame as (key, the value's msgpack bytes), in order, so
/// that a frame can be passed on with some entries replaced. Throws ProtocolError for a frame
/// that is not a msgpack map with str keys; decode_message() it first to bound what it builds.
[[nodiscard]] std::vector<std::pair<std::string, std::string>> message_entries(
    std::span<const std::uint8_t> frame);

/// The bytes per element of a numpy dtype string such as "<f4" or "|u1"; throws ProtocolError
/// naming `key` for dtypes openpi cannot send (object, void, complex) or malformed strings.
[[nodiscard]] std::size_t dtype_size(std::string_view dtype, std::string_view key);

/// Writes one msgpack message the way openpi's msgpack_numpy.Packer does:
///
///   MessageWriter w;
///   w.map(2);
///   w.key("actions"); w.array(actions);
///   w.key("server_timing"); w.json({{"infer_ms", 3.1}});
///   std::string bytes = w.bytes();
class MessageWriter {
 public:
  MessageWriter();
  ~MessageWriter();
  MessageWriter(const MessageWriter&) = delete;
  MessageWriter& operator=(const MessageWriter&) = delete;

  /// Starts a map of `entries` key/value pairs.
  void map(std::size_t entries);
  /// A str key.
  void key(std::string_view name);
  /// A numpy array (bin keys, raw data).
  void array(const NdArray& value);
  /// A str value.
  void string(std::string_view value);
  /// Plain data: maps with str keys, lists, numbers, strings, booleans, null.
  void json(const nlohmann::json& value);
  /// A value that is already msgpack (e.g. from message_entries()), as it is.
  void packed(std::string_view value);
  /// The message so far.
  [[nodiscard]] std::string bytes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tandem::wire
