#include "tandem/wire/observation_schema.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "tandem/core/error.hpp"

namespace tandem::wire {

namespace {

std::map<std::string, std::string> default_serve_keys(const WindowSpec& w) {
  std::map<std::string, std::string> keys{{"observation/state", "state"}, {"prompt", "prompt"}};
  for (std::size_t i = 0; i < w.image_keys.size(); ++i) {
    const std::string wire = i == 0   ? "observation/image"
                             : i == 1 ? "observation/wrist_image"
                                      : "observation/" + w.image_keys[i];
    keys[wire] = w.image_keys[i];
  }
  return keys;
}

std::string expected(const Field& f) {
  return f.dtype == "str" ? "a string"
                          : fmt::format("{} with shape [{}]", f.dtype, fmt::join(f.shape, ", "));
}

std::string keys_of(const Message& message) {
  std::vector<std::string> names;
  for (const auto& [k, _] : message) names.push_back(k);
  return names.empty() ? "none" : fmt::format("{}", fmt::join(names, ", "));
}

// images are bytes; states and the orientation float32 or float64
std::vector<std::string> accepted_dtypes(const Field& f) {
  if (f.dtype == "|u1") return {"|u1"};
  return {"<f4", "<f8"};
}

// an array's dtype and shape against field `f` (the one-frame shape is accepted when H is 1)
void check_header(const Field& f, int obs_horizon, const NdArray& a) {
  const std::vector<std::string> dtypes = accepted_dtypes(f);
  if (std::find(dtypes.begin(), dtypes.end(), a.dtype) == dtypes.end()) {
    throw ProtocolError(
        fmt::format("\"{}\" has dtype {}, expected {}", f.key, a.dtype, fmt::join(dtypes, " or ")));
  }
  const std::vector<std::int64_t> one_frame(f.shape.begin() + 1, f.shape.end());
  if (a.shape != f.shape && !(obs_horizon == 1 && a.shape == one_frame)) {
    throw ProtocolError(
        fmt::format("\"{}\" has shape {}, expected [{}] (H = {} frames, oldest "
                    "first)",
                    f.key, a.shape_text(), fmt::join(f.shape, ", "), obs_horizon));
  }
}

// the array under field `f`, checked against it
const NdArray& require_array(const Message& message, const Field& f, int obs_horizon) {
  const auto it = message.find(f.key);
  if (it == message.end()) {
    throw ProtocolError(fmt::format("observation has no \"{}\" (expected {}); its keys: {}", f.key,
                                    expected(f), keys_of(message)));
  }
  const NdArray* a = std::get_if<NdArray>(&it->second);
  if (!a) {
    throw ProtocolError(
        fmt::format("\"{}\" must be a numpy array ({}), got a plain value", f.key, expected(f)));
  }
  check_header(f, obs_horizon, *a);
  return *a;
}

// observation/eef_quat: one unit quaternion [qx, qy, qz, qw] as float32 or float64
Eigen::Vector4d measured_orientation(const Message& message, const Field& f) {
  const NdArray& a = require_array(message, f, 1);
  if (a.shape != f.shape) {  // require_array lets a one-frame field drop its frame axis
    throw ProtocolError(
        fmt::format("\"{}\" has shape {}, expected [4] (qx, qy, qz, qw)", f.key, a.shape_text()));
  }
  const std::vector<double> v = a.to_doubles(f.key);
  const Eigen::Vector4d q(v[0], v[1], v[2], v[3]);
  if (!q.allFinite() || !(q.norm() > 1e-6) || q.norm() > 1e6) {
    throw ProtocolError(fmt::format(
        "\"{}\" must be the robot's measured orientation as a unit quaternion [qx, qy, qz, qw] "
        "(the rotation limit starts from it), got [{}]",
        f.key, fmt::join(v, ", ")));
  }
  return q.normalized();
}

}  // namespace

ObservationSchema ObservationSchema::from_policy(const Policy& policy) {
  const PolicyConfig& c = policy.config();
  const nlohmann::json& dataset = policy.meta().dataset;
  ObservationSchema s;
  s.obs_horizon_ = c.window.obs_horizon;
  s.state_dim_ = policy.meta().state_dim;
  s.state_keys_ = c.window.state_keys;
  s.image_keys_ = c.window.image_keys;
  const nlohmann::json widths = dataset.value("state_widths", nlohmann::json::object());
  int total = 0;
  for (const std::string& key : s.state_keys_) {
    if (!widths.contains(key) || !widths[key].is_number_integer()) {
      throw ConfigError(fmt::format(
          "checkpoint: dataset.json has no state_widths for \"{}\" (retrain with this tandem "
          "version so that tandem serve can split observation/state)",
          key));
    }
    s.state_widths_.push_back(widths[key].get<int>());
    total += s.state_widths_.back();
  }
  if (total != s.state_dim_) {
    throw ConfigError(fmt::format("checkpoint: state_widths sum to {}, the policy reads {}", total,
                                  s.state_dim_));
  }
  const std::map<std::string, std::string> keys =
      c.serve_keys.empty() ? default_serve_keys(c.window) : c.serve_keys;
  std::vector<std::string> inputs{"state"};
  inputs.insert(inputs.end(), s.image_keys_.begin(), s.image_keys_.end());
  for (const std::string& input : inputs) {
    const auto it =
        std::find_if(keys.begin(), keys.end(), [&](const auto& kv) { return kv.second == input; });
    if (it == keys.end()) {
      throw ConfigError(
          fmt::format("policy.serve_keys maps no wire key to the policy input \"{}\" (e.g. "
                      "\"observation/state\": state)",
                      input));
    }
    Field f{it->first, input, {s.obs_horizon_}, "<f4"};
    if (input == "state") {
      f.shape.push_back(s.state_dim_);
    } else {
      const auto camera = static_cast<std::size_t>(
          std::find(s.image_keys_.begin(), s.image_keys_.end(), input) - s.image_keys_.begin());
      const ImageSize& size = policy.image_sizes()[camera];
      f.shape.insert(f.shape.end(), {size.height, size.width, 3});
      f.dtype = "|u1";
    }
    s.fields_.push_back(std::move(f));
  }
  if (!s.has_orientation()) {
    // the safety filter's rotation limit starts from the measured orientation, never from the
    // chunk itself: a policy that does not read it still needs it sent
    s.fields_.push_back({"observation/eef_quat", "eef_quat", {4}, "<f4"});
  }
  for (const auto& [wire, input] : keys) {
    if (input == "prompt") {
      s.fields_.push_back({wire, "prompt", {}, "str"});
    } else if (std::find(inputs.begin(), inputs.end(), input) == inputs.end()) {
      throw ConfigError(fmt::format(
          "policy.serve_keys: \"{}\" maps to \"{}\", which is not an input of this policy "
          "(state, prompt{}{})",
          wire, input, s.image_keys_.empty() ? "" : ", ", fmt::join(s.image_keys_, ", ")));
    }
  }
  return s;
}

ObservationSchema ObservationSchema::from_metadata(const nlohmann::json& metadata) {
  const auto need = [&](const char* name) -> const nlohmann::json& {
    if (!metadata.contains(name)) {
      throw ProtocolError(fmt::format(
          "server metadata has no \"{}\" (is it a tandem server? other openpi servers need "
          "the observation layout given explicitly)",
          name));
    }
    return metadata[name];
  };
  ObservationSchema s;
  try {
    s.obs_horizon_ = need("obs_horizon").get<int>();
    s.state_keys_ = need("state_keys").get<std::vector<std::string>>();
    s.image_keys_ = need("image_keys").get<std::vector<std::string>>();
    const nlohmann::json& widths = need("state_widths");
    for (const std::string& key : s.state_keys_) {
      s.state_widths_.push_back(widths.at(key).get<int>());
      s.state_dim_ += s.state_widths_.back();
    }
    for (const auto& field : need("observation_fields")) {
      s.fields_.push_back({field.at("key").get<std::string>(), field.at("input").get<std::string>(),
                           field.at("shape").get<std::vector<std::int64_t>>(),
                           field.at("dtype").get<std::string>()});
    }
  } catch (const nlohmann::json::exception& e) {
    throw ProtocolError(fmt::format("server metadata: {}", e.what()));
  }
  const auto is_image = [&](const std::string& input) {
    return std::find(s.image_keys_.begin(), s.image_keys_.end(), input) != s.image_keys_.end();
  };
  for (const std::string& key : s.image_keys_) {
    const auto fields = std::count_if(s.fields_.begin(), s.fields_.end(),
                                      [&](const Field& f) { return f.input == key; });
    if (fields != 1) {
      throw ProtocolError(
          fmt::format("server metadata: image key \"{}\" has {} observation fields, expected one",
                      key, fields));
    }
  }
  for (const Field& f : s.fields_) {
    if (f.input == "state" || f.input == "prompt" || f.input == "eef_quat") continue;
    if (!is_image(f.input)) {
      throw ProtocolError(fmt::format(
          "server metadata: observation field \"{}\" reads \"{}\", which is neither state, "
          "prompt, eef_quat nor one of the image_keys",
          f.key, f.input));
    }
    const auto& d = f.shape;
    if (d.size() != 4 || d[0] != s.obs_horizon_ || d[1] < 1 || d[1] > 4096 || d[2] < 1 ||
        d[2] > 4096 || d[3] != 3) {
      throw ProtocolError(fmt::format(
          "server metadata: observation field \"{}\" ({}) has shape [{}], expected [{}, height, "
          "width, 3] with sides of 1 to 4096 pixels",
          f.key, f.input, fmt::join(d, ", "), s.obs_horizon_));
    }
  }
  return s;
}

nlohmann::json ObservationSchema::shapes_json() const {
  nlohmann::json j = nlohmann::json::object();
  for (const Field& f : fields_) j[f.key] = {{"shape", f.shape}, {"dtype", f.dtype}};
  return j;
}

nlohmann::json ObservationSchema::to_json() const {
  nlohmann::json widths = nlohmann::json::object();
  for (std::size_t i = 0; i < state_keys_.size(); ++i) widths[state_keys_[i]] = state_widths_[i];
  nlohmann::json fields = nlohmann::json::array();
  for (const Field& f : fields_) {
    fields.push_back({{"key", f.key}, {"input", f.input}, {"shape", f.shape}, {"dtype", f.dtype}});
  }
  return {{"obs_horizon", obs_horizon_},  {"state_keys", state_keys_},
          {"state_widths", widths},       {"image_keys", image_keys_},
          {"observation_fields", fields}, {"observation_shapes", shapes_json()}};
}

DecodeLimits ObservationSchema::decode_limits() const {
  // the fields are numpy arrays (9 values each) and a prompt: what is left is room for a client's
  // extra keys, which are checked but not copied
  DecodeLimits limits = observation_limits();
  auto fields = std::make_shared<const std::map<std::string, Field>>([this] {
    std::map<std::string, Field> m;
    for (const Field& f : fields_) m.emplace(f.key, f);
    return m;
  }());
  limits.keep_key = [fields](const std::string& key) { return fields->contains(key); };
  limits.check_array = [fields, h = obs_horizon_](const std::string& key, const NdArray& header) {
    const auto it = fields->find(key);
    if (it != fields->end() && it->second.dtype != "str") check_header(it->second, h, header);
  };
  return limits;
}

std::size_t ObservationSchema::frame_bytes() const {
  std::size_t bytes = 64 * 1024;
  for (const Field& f : fields_) {
    std::size_t elements = 1;
    for (std::int64_t d : f.shape) elements *= static_cast<std::size_t>(d);
    bytes += f.dtype == "|u1" ? elements : 8 * elements;
  }
  return bytes;
}

int ObservationSchema::offset(const std::string& state_key) const {
  int at = 0;
  for (std::size_t i = 0; i < state_keys_.size(); ++i) {
    if (state_keys_[i] == state_key) return at;
    at += state_widths_[i];
  }
  return -1;
}

PolicyObservation ObservationSchema::decode(const Message& message) const {
  PolicyObservation o;
  std::optional<Eigen::Vector4d> measured_quat;
  std::map<std::string, ImageSeries> images;
  for (const Field& f : fields_) {
    if (f.input == "prompt") {
      const auto it = message.find(f.key);
      if (it != message.end() && !std::holds_alternative<std::string>(it->second))
        throw ProtocolError(fmt::format("\"{}\" must be a string", f.key));
      continue;
    }
    if (f.input == "eef_quat") {
      measured_quat = measured_orientation(message, f);
      continue;
    }
    if (f.input == "state") {
      const NdArray& a = require_array(message, f, obs_horizon_);
      const std::vector<double> v = a.to_doubles(f.key);
      for (std::size_t i = 0; i < v.size(); ++i) {
        // the policy computes in float: a larger float64 would become Inf
        if (!std::isfinite(v[i]) || std::abs(v[i]) > std::numeric_limits<float>::max()) {
          throw ProtocolError(
              fmt::format("\"{}\" has a non-finite value ({}) in frame {}, "
                          "entry {}",
                          f.key, v[i], i / state_dim_, i % state_dim_));
        }
      }
      o.states.resize(1, static_cast<Eigen::Index>(v.size()));
      for (std::size_t i = 0; i < v.size(); ++i)
        o.states(0, static_cast<Eigen::Index>(i)) = static_cast<float>(v[i]);
      continue;
    }
    const NdArray& a = require_array(message, f, obs_horizon_);
    ImageSeries s;
    s.height = static_cast<int>(f.shape[1]);
    s.width = static_cast<int>(f.shape[2]);
    s.pixels = a.data;
    images[f.input] = std::move(s);
  }
  for (const std::string& key : image_keys_) o.images.push_back(std::move(images.at(key)));
  // the deltas' origin: the newest frame's robot state
  const auto newest = [&](int at, int i) {
    return at < 0 ? std::numeric_limits<double>::quiet_NaN()
                  : static_cast<double>(o.states(0, (obs_horizon_ - 1) * state_dim_ + at + i));
  };
  StateVector ref;
  const int pos = offset("eef_pos"), quat = offset("eef_quat"), grip = offset("gripper");
  for (int i = 0; i < 3; ++i) ref(i) = newest(pos, i);
  for (int i = 0; i < 4; ++i) ref(3 + i) = measured_quat ? (*measured_quat)(i) : newest(quat, i);
  ref(7) = newest(grip, 0);
  o.reference = RobotState::from_vector(ref);
  return o;
}

void ObservationSchema::encode(const PolicyObservation& observation, const std::string& prompt,
                               MessageWriter& writer, std::size_t extra_entries) const {
  std::size_t entries = extra_entries;
  for (const Field& f : fields_) entries += f.input != "prompt" || !prompt.empty() ? 1 : 0;
  writer.map(entries);
  for (const Field& f : fields_) {
    if (f.input == "prompt") {
      if (prompt.empty()) continue;
      writer.key(f.key);
      writer.string(prompt);
    } else if (f.input == "state") {
      if (observation.states.size() != obs_horizon_ * state_dim_) {
        throw DataError(fmt::format(
            "remote policy: the observation has {} state values, the "
            "server expects {} ({} frames of {})",
            observation.states.size(), obs_horizon_ * state_dim_, obs_horizon_, state_dim_));
      }
      writer.key(f.key);
      writer.array(NdArray::from_floats(
          std::span<const float>(observation.states.data(),
                                 static_cast<std::size_t>(observation.states.size())),
          f.shape));
    } else if (f.input == "eef_quat") {
      const Eigen::Quaterniond& q = observation.reference.pose.orientation;
      const double xyzw[4] = {q.x(), q.y(), q.z(), q.w()};
      writer.key(f.key);
      writer.array(NdArray::from_doubles(std::span<const double>(xyzw, 4), {4}));
    } else {
      const auto at = std::find(image_keys_.begin(), image_keys_.end(), f.input);
      const auto i = static_cast<std::size_t>(at - image_keys_.begin());
      if (at == image_keys_.end() || i >= observation.images.size())
        throw DataError(fmt::format("remote policy: no camera image \"{}\"", f.input));
      const ImageSeries& s = observation.images[i];
      writer.key(f.key);
      writer.array(NdArray{"|u1", {obs_horizon_, s.height, s.width, 3}, s.pixels});
    }
  }
}

}  // namespace tandem::wire
