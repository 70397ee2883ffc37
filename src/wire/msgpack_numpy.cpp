#include "tandem/wire/msgpack_numpy.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cstring>
#include <limits>
#include <msgpack.hpp>

#include "tandem/core/error.hpp"

namespace tandem::wire {

namespace {

std::string_view raw_text(const msgpack::object& o) {
  if (o.type == msgpack::type::STR) return {o.via.str.ptr, o.via.str.size};
  if (o.type == msgpack::type::BIN) return {o.via.bin.ptr, o.via.bin.size};
  return {};
}

bool is_text(const msgpack::object& o) {
  return o.type == msgpack::type::STR || o.type == msgpack::type::BIN;
}

// the value of map entry `name` (a bin key as openpi writes it, or a str key), or null
const msgpack::object* field(const msgpack::object& map, std::string_view name) {
  for (std::uint32_t i = 0; i < map.via.map.size; ++i) {
    const msgpack::object_kv& kv = map.via.map.ptr[i];
    if (is_text(kv.key) && raw_text(kv.key) == name) return &kv.val;
  }
  return nullptr;
}

std::string where(const std::string& key) {
  return key.empty() ? "the message" : "\"" + key + "\"";
}

NdArray parse_ndarray(const msgpack::object& map, const std::string& key,
                      const DecodeLimits& limits) {
  const msgpack::object* data = field(map, "data");
  const msgpack::object* dtype = field(map, "dtype");
  const msgpack::object* shape = field(map, "shape");
  if (!data || !dtype || !shape) {
    throw ProtocolError(fmt::format(
        "{}: a numpy array needs the keys data, dtype and shape (msgpack_numpy)", where(key)));
  }
  if (!is_text(*dtype)) throw ProtocolError(fmt::format("{}: dtype must be a string", where(key)));
  if (!is_text(*data)) throw ProtocolError(fmt::format("{}: data must be bytes", where(key)));
  if (shape->type != msgpack::type::ARRAY) {
    throw ProtocolError(fmt::format("{}: shape must be a list of integers", where(key)));
  }
  NdArray a;
  a.dtype = std::string(raw_text(*dtype));
  const std::size_t item = dtype_size(a.dtype, key);
  // at most 2^32 elements (far beyond any frame), so the product cannot overflow
  std::uint64_t elements = 1;
  for (std::uint32_t i = 0; i < shape->via.array.size; ++i) {
    const msgpack::object& d = shape->via.array.ptr[i];
    if (d.type != msgpack::type::POSITIVE_INTEGER ||
        d.via.u64 > static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max())) {
      throw ProtocolError(
          fmt::format("{}: shape entries must be non-negative integers", where(key)));
    }
    a.shape.push_back(static_cast<std::int64_t>(d.via.u64));
    if (elements != 0 && d.via.u64 > std::numeric_limits<std::uint32_t>::max() / elements) {
      throw ProtocolError(fmt::format("{}: shape {} is too large", where(key), a.shape_text()));
    }
    elements *= d.via.u64;
  }
  const std::string_view bytes = raw_text(*data);
  if (bytes.size() != elements * item) {
    throw ProtocolError(
        fmt::format("{}: {} bytes of data for shape {} and dtype {} ({} bytes expected)",
                    where(key), bytes.size(), a.shape_text(), a.dtype, elements * item));
  }
  if (limits.check_array) limits.check_array(key, a);
  a.data.assign(bytes.begin(), bytes.end());
  return a;
}

Value scalar(const msgpack::object& o, const std::string& key) {
  switch (o.type) {
    case msgpack::type::NIL:
      return std::monostate{};
    case msgpack::type::BOOLEAN:
      return o.via.boolean;
    case msgpack::type::POSITIVE_INTEGER:
      if (o.via.u64 > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
        return static_cast<double>(o.via.u64);
      return static_cast<std::int64_t>(o.via.u64);
    case msgpack::type::NEGATIVE_INTEGER:
      return o.via.i64;
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64:
      return o.via.f64;
    case msgpack::type::STR:
      return std::string(o.via.str.ptr, o.via.str.size);
    case msgpack::type::BIN:
      return std::vector<std::uint8_t>(o.via.bin.ptr, o.via.bin.ptr + o.via.bin.size);
    case msgpack::type::ARRAY: {
      std::vector<double> values;
      for (std::uint32_t i = 0; i < o.via.array.size; ++i) {
        const Value v = scalar(o.via.array.ptr[i], key);
        if (const auto* x = std::get_if<double>(&v)) {
          values.push_back(*x);
        } else if (const auto* n = std::get_if<std::int64_t>(&v)) {
          values.push_back(static_cast<double>(*n));
        } else {
          throw ProtocolError(fmt::format(
              "{}: lists may hold only numbers (send arrays as numpy arrays)", where(key)));
        }
      }
      return NdArray::from_doubles(values, {static_cast<std::int64_t>(values.size())});
    }
    default:
      throw ProtocolError(
          fmt::format("{}: unsupported msgpack type (extension or nested map)", where(key)));
  }
}

void flatten(const msgpack::object& o, const std::string& key, const DecodeLimits& limits,
             Message& out) {
  const bool keep = key.empty() || !limits.keep_key || limits.keep_key(key);
  if (o.type != msgpack::type::MAP) {
    if (key.empty()) throw ProtocolError("the message must be a msgpack map of named values");
    if (out.contains(key)) throw ProtocolError(fmt::format("{} appears twice", where(key)));
    out.emplace(key, keep ? scalar(o, key) : Value());
    return;
  }
  if (field(o, "__ndarray__")) {
    if (key.empty()) throw ProtocolError("the message must be a map, not a bare numpy array");
    if (out.contains(key)) throw ProtocolError(fmt::format("{} appears twice", where(key)));
    out.emplace(key, keep ? Value(parse_ndarray(o, key, limits)) : Value());
    return;
  }
  if (field(o, "__npgeneric__")) {
    const msgpack::object* data = field(o, "data");
    if (!data || key.empty())
      throw ProtocolError(fmt::format("{}: a numpy scalar needs data", where(key)));
    if (out.contains(key)) throw ProtocolError(fmt::format("{} appears twice", where(key)));
    out.emplace(key, keep ? scalar(*data, key) : Value());
    return;
  }
  for (std::uint32_t i = 0; i < o.via.map.size; ++i) {
    const msgpack::object_kv& kv = o.via.map.ptr[i];
    if (kv.key.type != msgpack::type::STR) {
      throw ProtocolError(fmt::format("{}: map keys must be strings", where(key)));
    }
    const std::string name(kv.key.via.str.ptr, kv.key.via.str.size);
    flatten(kv.val, key.empty() ? name : key + "/" + name, limits, out);
  }
}

void pack_json(msgpack::packer<msgpack::sbuffer>& pk, const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::object:
      pk.pack_map(static_cast<std::uint32_t>(j.size()));
      for (const auto& [k, v] : j.items()) {
        pk.pack(k);
        pack_json(pk, v);
      }
      break;
    case nlohmann::json::value_t::array:
      pk.pack_array(static_cast<std::uint32_t>(j.size()));
      for (const auto& v : j) pack_json(pk, v);
      break;
    case nlohmann::json::value_t::string:
      pk.pack(j.get<std::string>());
      break;
    case nlohmann::json::value_t::boolean:
      pk.pack(j.get<bool>());
      break;
    case nlohmann::json::value_t::number_integer:
      pk.pack(j.get<std::int64_t>());
      break;
    case nlohmann::json::value_t::number_unsigned:
      pk.pack(j.get<std::uint64_t>());
      break;
    case nlohmann::json::value_t::number_float:
      pk.pack_double(j.get<double>());
      break;
    default:
      pk.pack_nil();
  }
}

// Counts the frame's values without building any, so that msgpack's unpacker (which allocates
// an object of 16-24 bytes per value, e.g. 1.2 GB for a 50 MB list of small integers) only runs
// on frames within the limits.
class ValueCounter : public msgpack::null_visitor {
 public:
  explicit ValueCounter(const DecodeLimits& limits) : limits_(limits) {}

  bool start_array(std::uint32_t items) {
    if (items > limits_.max_list_items) {
      return refuse(fmt::format("a list of {} items (at most {}; send arrays as numpy arrays)",
                                items, limits_.max_list_items));
    }
    return open(1 + std::size_t{items});
  }
  bool end_array() { return close(); }
  bool start_map(std::uint32_t entries) { return open(1 + 2 * std::size_t{entries}); }
  bool end_map() { return close(); }
  bool start_map_key() {
    in_key_ = true;
    return true;
  }
  bool end_map_key() {
    in_key_ = false;
    return true;
  }
  // a key's flattened length: the keys of the maps around it and its own, joined with "/"
  // (decoding refuses keys of other types)
  bool visit_str(const char* /*text*/, std::uint32_t size) {
    if (!in_key_ || depth_ == 0) return true;
    key_ends_.resize(depth_);
    key_ends_[depth_ - 1] = (depth_ > 1 ? key_ends_[depth_ - 2] + 1 : 0) + std::size_t{size};
    if (key_ends_[depth_ - 1] > limits_.max_key_bytes) {
      return refuse(fmt::format("a key of {} bytes with the maps' keys around it (at most {})",
                                key_ends_[depth_ - 1], limits_.max_key_bytes));
    }
    return true;
  }

  // set when the scan stopped on a limit (a parse error leaves it empty: unpacking reports it)
  [[nodiscard]] const std::string& refusal() const { return refusal_; }

 private:
  // a container counts itself and its items (keys and values) when it opens
  bool open(std::size_t values) {
    if (++depth_ > limits_.max_depth)
      return refuse(fmt::format("nested deeper than {} levels", limits_.max_depth));
    values_ += values;
    if (values_ > limits_.max_values)
      return refuse(fmt::format("more than {} values in the frame", limits_.max_values));
    return true;
  }
  bool close() {
    --depth_;
    return true;
  }
  bool refuse(std::string why) {
    refusal_ = std::move(why);
    return false;
  }

  const DecodeLimits& limits_;
  std::size_t values_ = 0;
  std::size_t depth_ = 0;
  bool in_key_ = false;
  std::vector<std::size_t> key_ends_;  // per open container: its flattened current key's length
  std::string refusal_;
};

template <typename T>
NdArray array_of(const char* dtype, std::span<const T> values, std::vector<std::int64_t> shape) {
  NdArray a{dtype, std::move(shape), {}};
  if (a.elements() != static_cast<std::int64_t>(values.size()))
    throw ProtocolError(
        fmt::format("array of {} values for shape {}", values.size(), a.shape_text()));
  a.data.resize(values.size() * sizeof(T));
  std::memcpy(a.data.data(), values.data(), a.data.size());
  return a;
}

}  // namespace

std::int64_t NdArray::elements() const {
  std::int64_t n = 1;
  for (std::int64_t d : shape) n *= d;
  return n;
}

std::string NdArray::shape_text() const { return fmt::format("[{}]", fmt::join(shape, ", ")); }

std::vector<double> NdArray::to_doubles(std::string_view key) const {
  const std::size_t n = static_cast<std::size_t>(elements());
  std::vector<double> out(n);
  if (dtype == "<f4" || dtype == "=f4") {
    for (std::size_t i = 0; i < n; ++i) {
      float v;
      std::memcpy(&v, data.data() + 4 * i, 4);
      out[i] = v;
    }
  } else if (dtype == "<f8" || dtype == "=f8") {
    std::memcpy(out.data(), data.data(), 8 * n);
  } else {
    throw ProtocolError(
        fmt::format("\"{}\": dtype {} where float32 (<f4) or float64 (<f8) is "
                    "expected",
                    key, dtype));
  }
  return out;
}

NdArray NdArray::from_doubles(std::span<const double> values, std::vector<std::int64_t> shape) {
  return array_of("<f8", values, std::move(shape));
}

NdArray NdArray::from_floats(std::span<const float> values, std::vector<std::int64_t> shape) {
  return array_of("<f4", values, std::move(shape));
}

std::size_t dtype_size(std::string_view dtype, std::string_view key) {
  const auto bad = [&](const char* why) {
    return ProtocolError(fmt::format("\"{}\": dtype \"{}\" {}", key, dtype, why));
  };
  std::string_view s = dtype;
  if (!s.empty() && (s[0] == '<' || s[0] == '>' || s[0] == '|' || s[0] == '=')) s.remove_prefix(1);
  if (s.size() < 2 || s.size() > 6) throw bad("is not a numpy dtype string such as <f4 or |u1");
  const char kind = s[0];
  std::size_t size = 0;
  for (char c : s.substr(1)) {
    if (c < '0' || c > '9') throw bad("is not a numpy dtype string such as <f4 or |u1");
    size = size * 10 + static_cast<std::size_t>(c - '0');
  }
  switch (kind) {
    case 'b':
      if (size == 1) return size;
      break;
    case 'i':
    case 'u':
      if (size == 1 || size == 2 || size == 4 || size == 8) return size;
      break;
    case 'f':
      if (size == 2 || size == 4 || size == 8) return size;
      break;
    case 'S':
      if (size >= 1) return size;
      break;
    case 'U':
      if (size >= 1) return 4 * size;
      break;
    default:
      throw bad("has a kind msgpack_numpy does not carry (object, void, complex, ...)");
  }
  throw bad("has an item size numpy does not have");
}

DecodeLimits observation_limits() {
  DecodeLimits limits;
  limits.max_values = 4096;
  limits.max_list_items = 1024;
  return limits;
}

void check_limits(std::span<const std::uint8_t> frame, const DecodeLimits& limits) {
  ValueCounter counter(limits);
  std::size_t offset = 0;
  (void)msgpack::parse(reinterpret_cast<const char*>(frame.data()), frame.size(), offset, counter);
  if (!counter.refusal().empty())
    throw ProtocolError(fmt::format("frame refused before decoding: {}", counter.refusal()));
}

Message decode_message(std::span<const std::uint8_t> frame, const DecodeLimits& limits) {
  const std::size_t n = frame.size();
  check_limits(frame, limits);
  // strings and bytes are bounded by the frame; lists and maps by the scan above
  const msgpack::unpack_limit limit(limits.max_list_items, limits.max_values, n, n, n,
                                    limits.max_depth);
  std::size_t offset = 0;
  msgpack::object_handle handle;
  try {
    // strings and bytes refer into the frame instead of being copied (flatten copies them once)
    const auto reference = [](msgpack::type::object_type, std::size_t, void*) { return true; };
    handle = msgpack::unpack(reinterpret_cast<const char*>(frame.data()), n, offset, reference,
                             nullptr, limit);
  } catch (const msgpack::insufficient_bytes&) {
    throw ProtocolError(fmt::format("malformed msgpack: the frame of {} bytes is truncated", n));
  } catch (const msgpack::depth_size_overflow&) {
    throw ProtocolError(
        fmt::format("malformed msgpack: nested deeper than {} levels", limits.max_depth));
  } catch (const std::bad_alloc&) {
    throw ProtocolError("malformed msgpack: sizes beyond what the frame can hold");
  } catch (const std::exception& e) {
    throw ProtocolError(fmt::format("malformed msgpack: {}", e.what()));
  }
  if (offset != n) {
    throw ProtocolError(
        fmt::format("malformed msgpack: {} bytes after the end of the message", n - offset));
  }
  Message out;
  flatten(handle.get(), "", limits, out);
  return out;
}

struct MessageWriter::Impl {
  msgpack::sbuffer buffer;
  msgpack::packer<msgpack::sbuffer> packer{buffer};
};

MessageWriter::MessageWriter() : impl_(std::make_unique<Impl>()) {}
MessageWriter::~MessageWriter() = default;

void MessageWriter::map(std::size_t entries) {
  impl_->packer.pack_map(static_cast<std::uint32_t>(entries));
}

void MessageWriter::key(std::string_view name) {
  impl_->packer.pack_str(static_cast<std::uint32_t>(name.size()));
  impl_->packer.pack_str_body(name.data(), static_cast<std::uint32_t>(name.size()));
}

void MessageWriter::array(const NdArray& value) {
  auto& pk = impl_->packer;
  const auto bin = [&pk](std::string_view s) {
    pk.pack_bin(static_cast<std::uint32_t>(s.size()));
    pk.pack_bin_body(s.data(), static_cast<std::uint32_t>(s.size()));
  };
  pk.pack_map(4);
  bin("__ndarray__");
  pk.pack_true();
  bin("data");
  pk.pack_bin(static_cast<std::uint32_t>(value.data.size()));
  pk.pack_bin_body(reinterpret_cast<const char*>(value.data.data()),
                   static_cast<std::uint32_t>(value.data.size()));
  bin("dtype");
  string(value.dtype);
  bin("shape");
  pk.pack_array(static_cast<std::uint32_t>(value.shape.size()));
  for (std::int64_t d : value.shape) pk.pack(d);
}

void MessageWriter::string(std::string_view value) { key(value); }

void MessageWriter::json(const nlohmann::json& value) { pack_json(impl_->packer, value); }

void MessageWriter::packed(std::string_view value) {
  impl_->buffer.write(value.data(), value.size());
}

std::vector<std::pair<std::string, std::string>> message_entries(
    std::span<const std::uint8_t> frame) {
  msgpack::object_handle handle;
  try {
    handle = msgpack::unpack(reinterpret_cast<const char*>(frame.data()), frame.size());
  } catch (const std::exception& e) {
    throw ProtocolError(fmt::format("malformed msgpack: {}", e.what()));
  }
  const msgpack::object& top = handle.get();
  if (top.type != msgpack::type::MAP) throw ProtocolError("a message must be a msgpack map");
  std::vector<std::pair<std::string, std::string>> entries;
  for (const msgpack::object_kv& kv : std::span(top.via.map.ptr, top.via.map.size)) {
    if (kv.key.type != msgpack::type::STR && kv.key.type != msgpack::type::BIN)
      throw ProtocolError("a message's keys must be strings");
    msgpack::sbuffer value;
    msgpack::pack(value, kv.val);
    entries.emplace_back(std::string(kv.key.via.str.ptr, kv.key.via.str.size),
                         std::string(value.data(), value.size()));
  }
  return entries;
}

std::string MessageWriter::bytes() const { return {impl_->buffer.data(), impl_->buffer.size()}; }

}  // namespace tandem::wire
