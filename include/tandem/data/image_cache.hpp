#pragma once
// Camera frames of a window set read on demand from the dataset file (docs/policies.md "Images
// on demand"): a bounded least-recently-used cache in front of HDF5 and a thread that reads ahead,
// so training memory does not grow with the number of demos.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

namespace tandem {

class Dataset;

/// Where one frame of a window set lives: demo (index into the demo list) and recorded frame.
struct FrameLocation {
  int demo = 0;
  int frame = 0;
};

/// Frames of several cameras, read lazily from one dataset file. Thread-safe.
class ImageCache {
 public:
  /// One camera: its key and frame size.
  struct Camera {
    std::string key;
    int height = 0;
    int width = 0;
  };
  /// Opens `file` for reading; `frames` are the set's frames in order (the same for every
  /// camera). Holds at most `capacity_bytes` of pixels (at least one frame of each camera).
  ImageCache(const std::filesystem::path& file, std::vector<std::string> demos,
             std::vector<FrameLocation> frames, std::vector<Camera> cameras,
             std::size_t capacity_bytes);
  ~ImageCache();
  ImageCache(const ImageCache&) = delete;
  ImageCache& operator=(const ImageCache&) = delete;

  /// Copies frame `frame` (index into the set's frames) of camera `camera` (index into the
  /// cameras) into `out`, height * width * 3 bytes. Throws DataError when the file cannot give it.
  void copy(int camera, int frame, std::uint8_t* out) const;
  /// Queues `frames` of every camera to be read in the background; returns at once. A frame the
  /// queue cannot hold before it is asked for is read when asked.
  void prefetch(const std::vector<int>& frames) const;

  /// What the cache did so far.
  struct Stats {
    std::size_t hits = 0;
    std::size_t misses = 0;      ///< frames read from the file when asked for
    std::size_t prefetched = 0;  ///< frames read by the prefetch thread
    std::size_t bytes = 0;       ///< pixels held now
    std::size_t capacity = 0;
  };
  [[nodiscard]] Stats stats() const;

 private:
  using Key = std::uint64_t;  // camera << 32 | frame
  using Entry = std::pair<Key, std::vector<std::uint8_t>>;
  [[nodiscard]] std::size_t frame_bytes(int camera) const;
  // the entry of (camera, frame), read from the file (with `lock` released) when not held
  const std::vector<std::uint8_t>& fetch(int camera, int frame, std::unique_lock<std::mutex>& lock,
                                         bool prefetching) const;
  void run_prefetch() const;

  std::unique_ptr<Dataset> dataset_;
  std::vector<std::string> demos_;
  std::vector<FrameLocation> frames_;
  std::vector<Camera> cameras_;
  std::size_t capacity_;
  mutable std::mutex mutex_;
  mutable std::mutex file_mutex_;  // one HDF5 read at a time, outside mutex_
  mutable std::list<Entry> lru_;   // most recently used first
  mutable std::unordered_map<Key, std::list<Entry>::iterator> index_;
  mutable std::size_t bytes_ = 0;
  mutable Stats stats_;
  mutable std::deque<int> queue_;
  mutable std::condition_variable wake_;
  mutable bool stop_ = false;
  std::thread prefetcher_;
};

}  // namespace tandem
