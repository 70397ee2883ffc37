#pragma once
// One recorded episode in memory, in the layout of the dataset file (SPEC §10).

#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace tandem {

/// Frames of images from one camera: N x H x W x 3, row-major, uint8.
struct ImageSeries {
  int height = 0;
  int width = 0;
  std::vector<std::uint8_t> pixels;  ///< N * H * W * 3 bytes
  /// Number of frames held.
  [[nodiscard]] std::size_t frames() const {
    return height * width == 0 ? 0 : pixels.size() / (static_cast<std::size_t>(height) * width * 3);
  }
};

/// Row-major float matrix for observation keys (N x dim).
using FrameMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A recorded episode.
struct EpisodeRecord {
  std::vector<double> timestamps;             ///< s since reset, one per frame
  std::map<std::string, FrameMatrix> obs;     ///< low-dimensional keys, N x dim
  std::map<std::string, ImageSeries> images;  ///< camera name -> frames
  FrameMatrix actions;                        ///< N x 8 absolute targets
  std::map<std::string, FrameMatrix> info;    ///< per-frame extras (rollouts: chunk, reward, ...)
  std::vector<std::int32_t> phase;            ///< latent collaborator phase per frame
  std::vector<std::int32_t> robot_phase;      ///< what the robot was doing per frame
  std::string events_json = "[]";             ///< labelled events, a JSON list
  std::string task;
  std::string profile;
  std::string collaborator_json = "{}";  ///< the person's parameters (sim::profile_json + episode)
  std::uint64_t seed = 0;
  bool success = false;
  double progress = 0.0;

  /// Number of frames.
  [[nodiscard]] std::size_t size() const { return timestamps.size(); }
  /// Throws DataError naming the key when an array's length differs from the timestamps'.
  void validate() const;
};

}  // namespace tandem
