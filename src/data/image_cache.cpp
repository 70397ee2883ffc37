#include "tandem/data/image_cache.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>

#include "tandem/core/error.hpp"
#include "tandem/data/dataset.hpp"

namespace tandem {

ImageCache::ImageCache(const std::filesystem::path& file, std::vector<std::string> demos,
                       std::vector<FrameLocation> frames, std::vector<Camera> cameras,
                       std::size_t capacity_bytes)
    : dataset_(std::make_unique<Dataset>(file)),
      demos_(std::move(demos)),
      frames_(std::move(frames)),
      cameras_(std::move(cameras)),
      capacity_(capacity_bytes) {
  for (const FrameLocation& f : frames_) {
    if (f.demo < 0 || static_cast<std::size_t>(f.demo) >= demos_.size() || f.frame < 0)
      throw DataError(fmt::format("{}: image cache: frame location out of range", file.string()));
  }
  std::size_t one_of_each = 0;
  for (std::size_t c = 0; c < cameras_.size(); ++c) one_of_each += frame_bytes(static_cast<int>(c));
  capacity_ = std::max(capacity_, one_of_each);
  stats_.capacity = capacity_;
  prefetcher_ = std::thread([this] { run_prefetch(); });
}

ImageCache::~ImageCache() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  prefetcher_.join();
}

std::size_t ImageCache::frame_bytes(int camera) const {
  const Camera& c = cameras_[static_cast<std::size_t>(camera)];
  return static_cast<std::size_t>(c.height) * c.width * 3;
}

const std::vector<std::uint8_t>& ImageCache::fetch(int camera, int frame,
                                                   std::unique_lock<std::mutex>& lock,
                                                   bool prefetching) const {
  const Key key = (static_cast<Key>(camera) << 32) | static_cast<std::uint32_t>(frame);
  const auto held = [&]() -> const std::vector<std::uint8_t>* {
    const auto it = index_.find(key);
    if (it == index_.end()) return nullptr;
    lru_.splice(lru_.begin(), lru_, it->second);
    if (!prefetching) ++stats_.hits;
    return &it->second->second;
  };
  if (const auto* pixels = held()) return *pixels;
  // Frames enter the cache only under file_mutex_, so once it is held the index tells whether the
  // other thread has just read this frame; reading it again would be the same file read twice.
  lock.unlock();
  const std::lock_guard<std::mutex> file_lock(file_mutex_);
  lock.lock();
  if (const auto* pixels = held()) return *pixels;
  std::vector<std::uint8_t> pixels(frame_bytes(camera));
  lock.unlock();
  const FrameLocation& where = frames_[static_cast<std::size_t>(frame)];
  try {
    dataset_->read_image_frame(demos_[static_cast<std::size_t>(where.demo)],
                               cameras_[static_cast<std::size_t>(camera)].key, where.frame,
                               pixels.data());
  } catch (...) {
    lock.lock();
    throw;
  }
  lock.lock();
  ++(prefetching ? stats_.prefetched : stats_.misses);
  bytes_ += pixels.size();
  lru_.emplace_front(key, std::move(pixels));
  index_[key] = lru_.begin();
  while (bytes_ > capacity_ && lru_.size() > 1) {
    bytes_ -= lru_.back().second.size();
    index_.erase(lru_.back().first);
    lru_.pop_back();
  }
  return lru_.front().second;
}

void ImageCache::copy(int camera, int frame, std::uint8_t* out) const {
  if (camera < 0 || static_cast<std::size_t>(camera) >= cameras_.size() || frame < 0 ||
      static_cast<std::size_t>(frame) >= frames_.size()) {
    throw DataError(
        fmt::format("image cache: camera {} frame {} is out of range ({} cameras, {} "
                    "frames)",
                    camera, frame, cameras_.size(), frames_.size()));
  }
  std::unique_lock<std::mutex> lock(mutex_);
  const std::vector<std::uint8_t>& pixels = fetch(camera, frame, lock, false);
  std::memcpy(out, pixels.data(), pixels.size());
}

void ImageCache::prefetch(const std::vector<int>& frames) const {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    std::size_t per_frame = 0;
    for (std::size_t c = 0; c < cameras_.size(); ++c) per_frame += frame_bytes(static_cast<int>(c));
    // never queue more than the cache holds: what would be evicted before use is not read ahead
    const std::size_t most =
        std::max<std::size_t>(1, capacity_ / std::max<std::size_t>(1, per_frame));
    for (const int f : frames) {
      if (f < 0 || static_cast<std::size_t>(f) >= frames_.size()) continue;
      queue_.push_back(f);
      if (queue_.size() > most) queue_.pop_front();
    }
  }
  wake_.notify_one();
}

void ImageCache::run_prefetch() const {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [this] { return stop_ || !queue_.empty(); });
    if (stop_) return;
    const int frame = queue_.front();
    queue_.pop_front();
    for (std::size_t c = 0; c < cameras_.size() && !stop_; ++c) {
      try {
        (void)fetch(static_cast<int>(c), frame, lock, true);
      } catch (const Error&) {
        // a frame the file cannot give fails where it is asked for, with its message
      }
    }
  }
}

ImageCache::Stats ImageCache::stats() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  Stats s = stats_;
  s.bytes = bytes_;
  return s;
}

}  // namespace tandem
