#pragma once
// Training windows from recorded demonstrations: downsampled to the policy rate, observation
// horizon H, action chunks of T_p in the mask's action space (SPEC §1, §2, §7).

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "tandem/core/action.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/data/image_cache.hpp"

namespace tandem {

/// What a window holds and how it is cut.
struct WindowSpec {
  int obs_horizon = 2;                  ///< H frames per observation, the newest last
  int t_pred = 16;                      ///< T_p actions per chunk
  double policy_rate_hz = 10.0;         ///< the rate windows are cut at
  std::vector<std::string> state_keys;  ///< low-dimensional obs keys, concatenated per frame
  std::vector<std::string> image_keys;  ///< camera image keys (e.g. "scene_image"), optional
  ActionMask mask = ActionMask::delta_position();
  /// Throws ConfigError naming the field when a value is out of range.
  void validate() const;
};

/// All windows of a set of demos, in memory. Rows are windows.
struct WindowSet {
  int state_dim = 0;              ///< values per frame (sum of the state keys' widths)
  std::vector<int> state_widths;  ///< values per frame of each state key, in key order
  FrameMatrix states;             ///< N x (H * state_dim), raw, oldest frame first
  FrameMatrix actions;            ///< N x (T_p * 8), the mask's action space, row-major per chunk
  FrameMatrix reference;  ///< N x 8: the robot state [x y z qx qy qz qw g] of the newest frame
  std::vector<int> demo;  ///< N: index into `demos` of each window's demo
  std::vector<std::string> demos;
  /// Per image key: every downsampled frame of every demo (frames x h x w x 3); only the size
  /// when `image_cache` holds the frames.
  std::map<std::string, ImageSeries> images;
  /// Frames read on demand from the dataset file (cameras in `images`' key order), or null.
  std::shared_ptr<const ImageCache> image_cache;
  /// N x H indices into `images` frames (the same for every camera), oldest first.
  std::vector<int> image_frames;
  /// FNV-1a hash of the states and actions, to recognise the data a checkpoint was trained on.
  std::uint64_t fingerprint = 0;

  /// Number of windows.
  [[nodiscard]] int size() const { return static_cast<int>(states.rows()); }
  /// Frames per observation, H.
  [[nodiscard]] int obs_horizon() const {
    return state_dim == 0 ? 0 : static_cast<int>(states.cols()) / state_dim;
  }
  /// The raw states of windows `indices`, in that order.
  [[nodiscard]] FrameMatrix gather_states(const std::vector<std::int64_t>& indices) const;
  /// Per image key, the H frames of each of windows `indices` (observation-major).
  [[nodiscard]] std::vector<ImageSeries> gather_images(
      const std::vector<std::string>& keys, const std::vector<std::int64_t>& indices) const;
  /// Starts reading the frames of windows `indices` ahead (with an image cache; else nothing).
  void prefetch_images(const std::vector<std::int64_t>& indices) const;
};

/// Cuts the windows of `demos` (names in `dataset`). Frame k of a demo (at the policy rate) is
/// recorded frame k * stride, stride = fps / policy_rate; its observation stacks frames k-H+1..k
/// (the first frame repeated before the start); action j of its chunk is the command of recorded
/// frame (k + j) * stride + stride - 1 (the target for the end of that policy step), the last one
/// repeated past the episode's end, made relative to the robot state of frame k on the mask's
/// delta dimensions. Throws DataError naming the file, demo and key when a key is missing or has
/// the wrong width, and ConfigError when fps is not a multiple of the policy rate. With
/// `image_cache_bytes` > 0 camera frames stay in the file and are read through an ImageCache of
/// that size; with 0 they are loaded into memory.
[[nodiscard]] WindowSet make_windows(const Dataset& dataset, const std::vector<std::string>& demos,
                                     const WindowSpec& spec, const std::string& file_name,
                                     std::size_t image_cache_bytes = 0);

/// The keys named by `patterns` among `available`, in pattern order: a pattern is an exact key
/// or holds one '*' matching any text (e.g. "*_pos": every position key, sorted). Throws
/// DataError naming `where` when a pattern matches nothing.
[[nodiscard]] std::vector<std::string> resolve_keys(const std::vector<std::string>& patterns,
                                                    const std::vector<std::string>& available,
                                                    const std::string& where);

/// The robot state [x y z qx qy qz qw g] of every frame of an episode, from its eef_pos, eef_quat
/// and gripper keys; throws DataError naming `where` when one is missing.
[[nodiscard]] FrameMatrix robot_states(const EpisodeRecord& episode, const std::string& where);

}  // namespace tandem
