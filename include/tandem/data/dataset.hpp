#pragma once
// HDF5 datasets of demonstrations and rollouts in robomimic's layout (SPEC §10), readable with
// h5py: /data (attributes task, fps, tandem_version, env_config), /data/demo_<i>/{obs/<key>,
// actions, timestamps, phase, robot_phase, events}, /mask/{train, valid}.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "tandem/data/episode.hpp"

namespace tandem {

/// Metadata of a whole dataset file.
struct DatasetInfo {
  std::string task;
  double fps = 20.0;
  std::string env_config_json = "{}";            ///< the simulator settings, as JSON
  std::map<std::string, int> phase_codes;        ///< collaborator phase name -> code
  std::map<std::string, int> robot_phase_codes;  ///< robot phase name -> code
};

/// Writes a dataset episode by episode. Everything goes to `<path>.partial`, flushed after each
/// episode (after a crash it holds every completed episode and opens in h5py); close() writes the
/// train/valid masks and renames it to `path`.
class DatasetWriter {
 public:
  /// Creates `<path>.partial`; throws DataError naming the path when it cannot be created, or
  /// when `path` or `<path>.partial` (an interrupted recording's episodes) already exists and
  /// `overwrite` is false: a recording is never replaced by accident.
  DatasetWriter(const std::filesystem::path& path, const DatasetInfo& info, bool overwrite = false);
  ~DatasetWriter();
  DatasetWriter(const DatasetWriter&) = delete;
  DatasetWriter& operator=(const DatasetWriter&) = delete;

  /// Which mask an appended demo is listed in.
  enum class Split {
    by_position,  ///< decided by close(valid_every) from the demo's index
    train,
    valid,
  };

  /// Appends /data/demo_<n>; throws DataError when the episode is inconsistent.
  void append(const EpisodeRecord& episode, Split split = Split::by_position);
  /// Writes /mask/train and /mask/valid (every `valid_every`-th demo appended by position is a
  /// validation demo), closes the file and renames it into place.
  void close(int valid_every = 10);
  /// Episodes written so far.
  [[nodiscard]] int episodes() const { return count_; }

 private:
  std::filesystem::path path_;
  std::filesystem::path partial_;
  long long file_ = -1;  // hid_t
  int count_ = 0;
  std::vector<std::pair<std::string, Split>> names_;
  std::int64_t frames_ = 0;  // frames in all appended episodes, for /data's `total`
};

/// The extent of one camera's images in a demo.
struct ImageShape {
  int frames = 0;
  int height = 0;
  int width = 0;
};

/// A dataset file opened for reading.
class Dataset {
 public:
  /// Opens `path`; throws DataError naming the file when it is not a tandem/robomimic dataset.
  explicit Dataset(const std::filesystem::path& path);
  ~Dataset();
  Dataset(const Dataset&) = delete;
  Dataset& operator=(const Dataset&) = delete;

  /// The file.
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  /// File-level metadata.
  [[nodiscard]] const DatasetInfo& info() const { return info_; }
  /// Demo names (demo_0, demo_1, ...) in numeric order.
  [[nodiscard]] const std::vector<std::string>& demos() const { return demos_; }
  /// Whether the file has /mask (an interrupted recording's .partial file has none).
  [[nodiscard]] bool has_masks() const;
  /// Names listed in /mask/<name> ("train" or "valid"); throws DataError if absent.
  [[nodiscard]] std::vector<std::string> mask(const std::string& name) const;
  /// Reads one demo completely (images included when `with_images`); throws DataError naming the
  /// demo and key on a missing or malformed array.
  [[nodiscard]] EpisodeRecord read(const std::string& demo, bool with_images = false) const;
  /// Frames, height and width of camera `key` of `demo` without reading a pixel; throws
  /// DataError naming demo and key when it is missing or not N x H x W x 3 uint8.
  [[nodiscard]] ImageShape image_shape(const std::string& demo, const std::string& key) const;
  /// Reads frame `frame` of camera `key` of `demo` (height * width * 3 bytes) into `out`: one
  /// HDF5 chunk with tandem's recordings. Throws DataError when out of range.
  void read_image_frame(const std::string& demo, const std::string& key, int frame,
                        std::uint8_t* out) const;

 private:
  std::filesystem::path path_;
  long long file_ = -1;  // hid_t
  DatasetInfo info_;
  std::vector<std::string> demos_;
};

/// How merge_datasets() writes.
struct MergeOptions {
  bool overwrite = false;  ///< replace an existing output file
  /// Leave out the demos whose episode did not complete (every idle trial among them); a merge
  /// that keeps none throws DataError.
  bool successful_only = false;
  std::function<void(int done, int total)> on_demo = {};  ///< progress, once per input demo
};

/// Copies every demo of `inputs` (every completed one with options.successful_only), in order, into
/// a new dataset `out` (demo_0, demo_1, ...), each keeping the train / valid mask it had and all
/// its arrays and attributes: several recordings made in parallel become one training set. Throws
/// DataError naming the files and the field when the inputs differ in task, rate, simulator
/// settings, phase codes or cameras and image sizes, and refuses an existing `out` unless
/// options.overwrite. Returns the number of demos written.
int merge_datasets(const std::vector<std::filesystem::path>& inputs,
                   const std::filesystem::path& out, const MergeOptions& options = {});

}  // namespace tandem
