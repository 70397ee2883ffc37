#pragma once
// Which wire keys a served policy reads ("observation/state", "observation/image", ...), with
// their shapes and dtypes: checked on every request and announced in the metadata.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tandem/policy/policy.hpp"
#include "tandem/wire/msgpack_numpy.hpp"

namespace tandem::wire {

/// One observation entry.
struct Field {
  std::string key;                  ///< wire key, e.g. "observation/state"
  std::string input;                ///< "state", an image key ("scene_image") or "prompt"
  std::vector<std::int64_t> shape;  ///< [H, state_dim] or [H, height, width, 3]; empty: prompt
  std::string dtype;                ///< "<f4" (float64 "<f8" is accepted too), "|u1" or "str"
};

/// The mapping from wire observations to a policy's inputs: the checkpoint's
/// policy.serve_keys (wire key -> "state" | image key | "prompt"), defaulting to openpi's names
/// (state -> observation/state, first camera -> observation/image, second ->
/// observation/wrist_image). A state is H frames of the policy's state_keys concatenated.
/// Optional request fields for Real-Time Chunking over the wire (docs/transitions.md): the
/// client's committed plan as absolute targets, float64 [P, 8] with row 0 for the observation's
/// step (1 <= P <= T_p), and the measured delay in control steps (an integer >= 0). A plain
/// openpi client sends neither.
inline constexpr const char* kRtcPrefixKey = "tandem/rtc_prefix";
inline constexpr const char* kRtcDelayKey = "tandem/rtc_delay_steps";

class ObservationSchema {
 public:
  /// The schema of a trained policy; throws ConfigError when serve_keys maps an unknown input
  /// or leaves one of the policy's inputs without a wire key.
  static ObservationSchema from_policy(const Policy& policy);
  /// The schema a tandem server announced (its metadata); throws ProtocolError naming a
  /// missing field.
  static ObservationSchema from_metadata(const nlohmann::json& metadata);

  /// The fields, in a fixed order (state first).
  [[nodiscard]] const std::vector<Field>& fields() const { return fields_; }
  /// Frames per observation, H.
  [[nodiscard]] int obs_horizon() const { return obs_horizon_; }
  /// The state keys, in the order they are concatenated.
  [[nodiscard]] const std::vector<std::string>& state_keys() const { return state_keys_; }
  /// The policy's image keys, in its order; each has exactly one field of shape
  /// [H, height, width, 3].
  [[nodiscard]] const std::vector<std::string>& image_keys() const { return image_keys_; }
  /// `observation_shapes` of the metadata: key -> {shape, dtype}.
  [[nodiscard]] nlohmann::json shapes_json() const;
  /// state_keys, state_widths, obs_horizon and observation_shapes, for the metadata.
  [[nodiscard]] nlohmann::json to_json() const;

  /// The policy observation in `message`. Throws ProtocolError naming the key for a missing key,
  /// a wrong dtype or shape, or a NaN/Inf state value. The reference state's position comes from
  /// eef_pos; orientation and gripper from eef_quat and gripper when the state has them
  /// (`has_orientation()`, `has_gripper()`), else they are left as NaN for the caller to fill.
  [[nodiscard]] PolicyObservation decode(const Message& message) const;
  /// Limits for decoding this schema's frames: a few thousand values (the fields, a prompt and a
  /// client's extra keys); each field's dtype and shape checked before its data is copied; keys
  /// the schema does not read parsed but not copied.
  [[nodiscard]] DecodeLimits decode_limits() const;
  /// The largest frame a client following the schema sends: every field as float64 (images as
  /// bytes) plus 64 KiB for keys, a prompt and extra entries.
  [[nodiscard]] std::size_t frame_bytes() const;
  /// Writes `observation` as a message (client side); `prompt` is sent when the schema has one.
  /// The map is sized for `extra_entries` more key/value pairs that the caller writes next.
  void encode(const PolicyObservation& observation, const std::string& prompt,
              MessageWriter& writer, std::size_t extra_entries = 0) const;
  /// True when the state carries eef_pos.
  [[nodiscard]] bool has_position() const { return offset("eef_pos") >= 0; }
  /// True when the state carries eef_quat.
  [[nodiscard]] bool has_orientation() const { return offset("eef_quat") >= 0; }
  /// True when the state carries the gripper.
  [[nodiscard]] bool has_gripper() const { return offset("gripper") >= 0; }

 private:
  [[nodiscard]] int offset(const std::string& state_key) const;

  std::vector<Field> fields_;
  int obs_horizon_ = 1;
  int state_dim_ = 0;
  std::vector<std::string> state_keys_;
  std::vector<int> state_widths_;
  std::vector<std::string> image_keys_;  ///< the policy's order
};

}  // namespace tandem::wire
