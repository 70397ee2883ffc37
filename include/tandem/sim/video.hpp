#pragma once
// Videos of rendered frames: VP9 in WebM through Debian's libavcodec / libavformat, which every
// browser plays, so a report page can show a trial as it ran.

#include <filesystem>
#include <memory>

#include "tandem/core/image.hpp"

namespace tandem::sim {

/// Encodes RGB frames of one size into a VP9 WebM file, written atomically by finish():
///
///   WebmWriter video("trial.webm", 640, 240, 10);
///   for (const Image& frame : frames) video.add(frame);
///   video.finish();
class WebmWriter {
 public:
  /// Throws ConfigError naming the path unless width and height are even and positive (4:2:0
  /// chroma) and 1 <= fps <= 120, Error when the encoder cannot be opened.
  WebmWriter(std::filesystem::path path, int width, int height, int fps);
  ~WebmWriter();
  WebmWriter(const WebmWriter&) = delete;
  WebmWriter& operator=(const WebmWriter&) = delete;

  /// Appends one frame, shown for 1 / fps s; throws DataError for a frame of another size and
  /// Error after finish().
  void add(const Image& frame);
  /// Flushes the encoder and writes the file (nothing is written before); throws Error naming
  /// the path when encoding or writing fails, or when no frame was added.
  void finish();
  /// Frames added so far.
  [[nodiscard]] int frames() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tandem::sim
