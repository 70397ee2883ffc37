#include "tandem/data/windows.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "tandem/core/error.hpp"

namespace tandem {

void WindowSpec::validate() const {
  if (obs_horizon < 1)
    throw ConfigError(fmt::format("obs_horizon must be >= 1, got {}", obs_horizon));
  if (t_pred < 1) throw ConfigError(fmt::format("t_pred must be >= 1, got {}", t_pred));
  if (!std::isfinite(policy_rate_hz) || policy_rate_hz <= 0.0)
    throw ConfigError(fmt::format("policy_rate_hz must be positive, got {}", policy_rate_hz));
  if (state_keys.empty()) throw ConfigError("state_keys must name at least one observation key");
}

namespace {

const FrameMatrix& require_key(const EpisodeRecord& e, const std::string& key,
                               const std::string& where, int width = -1) {
  const auto it = e.obs.find(key);
  if (it == e.obs.end()) {
    std::string known;
    for (const auto& [k, _] : e.obs) known += (known.empty() ? "" : ", ") + k;
    throw DataError(
        fmt::format("{}: missing observation key \"{}\" (the demo has: {})", where, key, known));
  }
  if (width >= 0 && it->second.cols() != width) {
    throw DataError(fmt::format("{}: observation \"{}\" has {} columns, expected {}", where, key,
                                it->second.cols(), width));
  }
  return it->second;
}

void fnv1a(std::uint64_t& h, const float* data, std::size_t count) {
  const auto* bytes = reinterpret_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < count * sizeof(float); ++i) {
    h ^= bytes[i];
    h *= 1099511628211ULL;
  }
}

}  // namespace

FrameMatrix WindowSet::gather_states(const std::vector<std::int64_t>& indices) const {
  FrameMatrix out(static_cast<Eigen::Index>(indices.size()), states.cols());
  for (std::size_t i = 0; i < indices.size(); ++i)
    out.row(static_cast<Eigen::Index>(i)) = states.row(indices[i]);
  return out;
}

std::vector<ImageSeries> WindowSet::gather_images(const std::vector<std::string>& keys,
                                                  const std::vector<std::int64_t>& indices) const {
  const int horizon = obs_horizon();
  std::vector<ImageSeries> out;
  for (const std::string& key : keys) {
    const ImageSeries& all = images.at(key);
    const int camera = static_cast<int>(std::distance(images.begin(), images.find(key)));
    ImageSeries s{all.height, all.width, {}};
    const std::size_t bytes = static_cast<std::size_t>(all.height) * all.width * 3;
    s.pixels.resize(indices.size() * static_cast<std::size_t>(horizon) * bytes);
    std::uint8_t* target = s.pixels.data();
    for (const std::int64_t index : indices) {
      for (int f = 0; f < horizon; ++f) {
        const int frame = image_frames[static_cast<std::size_t>(index * horizon + f)];
        if (image_cache) {
          image_cache->copy(camera, frame, target);
        } else {
          std::copy_n(all.pixels.data() + static_cast<std::size_t>(frame) * bytes, bytes, target);
        }
        target += bytes;
      }
    }
    out.push_back(std::move(s));
  }
  return out;
}

void WindowSet::prefetch_images(const std::vector<std::int64_t>& indices) const {
  if (!image_cache) return;
  const int horizon = obs_horizon();
  std::vector<int> frames;
  frames.reserve(indices.size() * static_cast<std::size_t>(horizon));
  for (const std::int64_t index : indices) {
    for (int f = 0; f < horizon; ++f)
      frames.push_back(image_frames[static_cast<std::size_t>(index * horizon + f)]);
  }
  image_cache->prefetch(frames);
}

std::vector<std::string> resolve_keys(const std::vector<std::string>& patterns,
                                      const std::vector<std::string>& available,
                                      const std::string& where) {
  std::vector<std::string> keys;
  for (const std::string& pattern : patterns) {
    const auto star = pattern.find('*');
    bool matched = false;
    for (const std::string& key : available) {
      const bool match = star == std::string::npos ? key == pattern
                                                   : key.size() + 1 >= pattern.size() &&
                                                         key.starts_with(pattern.substr(0, star)) &&
                                                         key.ends_with(pattern.substr(star + 1));
      if (match && std::find(keys.begin(), keys.end(), key) == keys.end()) {
        keys.push_back(key);
        matched = true;
      } else if (match) {
        matched = true;
      }
    }
    if (!matched) {
      std::string known;
      for (const std::string& k : available) known += (known.empty() ? "" : ", ") + k;
      throw DataError(fmt::format("{}: no observation key matches \"{}\" (available: {})", where,
                                  pattern, known));
    }
  }
  return keys;
}

FrameMatrix robot_states(const EpisodeRecord& episode, const std::string& where) {
  const FrameMatrix& pos = require_key(episode, "eef_pos", where, 3);
  const FrameMatrix& quat = require_key(episode, "eef_quat", where, 4);
  const FrameMatrix& grip = require_key(episode, "gripper", where, 1);
  FrameMatrix s(pos.rows(), kStateDim);
  s << pos, quat, grip;
  return s;
}

WindowSet make_windows(const Dataset& dataset, const std::vector<std::string>& demos,
                       const WindowSpec& spec, const std::string& file_name,
                       std::size_t image_cache_bytes) {
  const bool lazy = image_cache_bytes > 0;
  std::vector<FrameLocation> frame_locations;
  spec.validate();
  const double ratio = dataset.info().fps / spec.policy_rate_hz;
  const int stride = static_cast<int>(std::lround(ratio));
  if (stride < 1 || std::abs(ratio - stride) > 1e-6) {
    throw ConfigError(
        fmt::format("{}: the recording rate {} Hz is not a whole multiple of the policy rate {} Hz",
                    file_name, dataset.info().fps, spec.policy_rate_hz));
  }
  const int h_obs = spec.obs_horizon;
  const int a_dim = kStateDim;
  WindowSet set;
  set.demos = demos;
  std::vector<FrameMatrix> state_blocks, action_blocks, reference_blocks;
  int total = 0;
  int image_frames_so_far = 0;
  for (std::size_t d = 0; d < demos.size(); ++d) {
    const std::string where = fmt::format("{}: /data/{}", file_name, demos[d]);
    const EpisodeRecord e = dataset.read(demos[d], !spec.image_keys.empty() && !lazy);
    const auto n = static_cast<int>(e.size());
    if (n == 0) continue;
    if (e.actions.cols() != a_dim) {
      throw DataError(fmt::format("{}: actions have {} columns, expected {} (x y z qx qy qz qw g)",
                                  where, e.actions.cols(), a_dim));
    }
    int width = 0;
    std::vector<const FrameMatrix*> keys;
    std::vector<int> widths;
    for (const std::string& key : spec.state_keys) {
      keys.push_back(&require_key(e, key, where));
      widths.push_back(static_cast<int>(keys.back()->cols()));
      width += widths.back();
    }
    if (set.state_dim != 0 && width != set.state_dim) {
      throw DataError(fmt::format("{}: the state keys give {} values per frame, other demos {}",
                                  where, width, set.state_dim));
    }
    set.state_dim = width;
    set.state_widths = widths;
    const FrameMatrix robot = robot_states(e, where);
    const int frames = (n + stride - 1) / stride;
    FrameMatrix states(frames, h_obs * width);
    FrameMatrix actions(frames, spec.t_pred * a_dim);
    FrameMatrix reference(frames, a_dim);
    for (int k = 0; k < frames; ++k) {
      for (int h = 0; h < h_obs; ++h) {
        const int frame = std::max(0, k - (h_obs - 1 - h)) * stride;
        int column = h * width;
        for (const FrameMatrix* m : keys) {
          states.block(k, column, 1, m->cols()) = m->row(frame);
          column += static_cast<int>(m->cols());
        }
        if (!spec.image_keys.empty())
          set.image_frames.push_back(image_frames_so_far + std::max(0, k - (h_obs - 1 - h)));
      }
      const RobotState ref =
          RobotState::from_vector(robot.row(k * stride).transpose().cast<double>());
      reference.row(k) = robot.row(k * stride);
      ActionChunk absolute(spec.t_pred, a_dim);
      for (int j = 0; j < spec.t_pred; ++j) {
        const int frame = std::min(n - 1, (k + j) * stride + stride - 1);
        absolute.row(j) = e.actions.row(frame).cast<double>();
      }
      const ActionChunk relative = to_relative(absolute, spec.mask, ref);
      for (int j = 0; j < spec.t_pred; ++j)
        actions.block(k, j * a_dim, 1, a_dim) = relative.row(j).cast<float>();
    }
    for (const std::string& key : spec.image_keys) {
      const auto it = e.images.find(key);
      if (!lazy && it == e.images.end()) {
        throw DataError(
            fmt::format("{}: missing image key \"{}\" that the config needs", where, key));
      }
      const ImageShape shape = lazy ? dataset.image_shape(demos[d], key)
                                    : ImageShape{static_cast<int>(it->second.frames()),
                                                 it->second.height, it->second.width};
      if (shape.frames != n) {
        throw DataError(fmt::format("{}: image \"{}\" has {} frames, the episode {}", where, key,
                                    shape.frames, n));
      }
      ImageSeries& out = set.images[key];
      if (out.height == 0) {
        out.height = shape.height;
        out.width = shape.width;
      } else if (out.height != shape.height || out.width != shape.width) {
        throw DataError(fmt::format("{}: image \"{}\" is {}x{}, other demos {}x{}", where, key,
                                    shape.height, shape.width, out.height, out.width));
      }
      if (lazy) continue;
      const std::size_t bytes = static_cast<std::size_t>(out.height) * out.width * 3;
      for (int k = 0; k < frames; ++k) {
        const auto* first = it->second.pixels.data() + static_cast<std::size_t>(k) * stride * bytes;
        out.pixels.insert(out.pixels.end(), first, first + bytes);
      }
    }
    if (lazy && !spec.image_keys.empty()) {
      for (int k = 0; k < frames; ++k) frame_locations.push_back({static_cast<int>(d), k * stride});
    }
    image_frames_so_far += frames;
    state_blocks.push_back(std::move(states));
    action_blocks.push_back(std::move(actions));
    reference_blocks.push_back(std::move(reference));
    set.demo.insert(set.demo.end(), static_cast<std::size_t>(frames), static_cast<int>(d));
    total += frames;
  }
  if (total == 0) {
    throw DataError(fmt::format("{}: the selected demos hold no frames", file_name));
  }
  set.states.resize(total, h_obs * set.state_dim);
  set.actions.resize(total, spec.t_pred * a_dim);
  set.reference.resize(total, a_dim);
  int row = 0;
  for (std::size_t b = 0; b < state_blocks.size(); ++b) {
    const auto rows = state_blocks[b].rows();
    set.states.middleRows(row, rows) = state_blocks[b];
    set.actions.middleRows(row, rows) = action_blocks[b];
    set.reference.middleRows(row, rows) = reference_blocks[b];
    row += static_cast<int>(rows);
  }
  if (lazy && !set.images.empty()) {
    std::vector<ImageCache::Camera> cameras;
    for (const auto& [key, series] : set.images)
      cameras.push_back({key, series.height, series.width});
    set.image_cache = std::make_shared<const ImageCache>(
        dataset.path(), demos, std::move(frame_locations), std::move(cameras), image_cache_bytes);
  }
  std::uint64_t h = 1469598103934665603ULL;
  fnv1a(h, set.states.data(), static_cast<std::size_t>(set.states.size()));
  fnv1a(h, set.actions.data(), static_cast<std::size_t>(set.actions.size()));
  set.fingerprint = h;
  return set;
}

}  // namespace tandem
