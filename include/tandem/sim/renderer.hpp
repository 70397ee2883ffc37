#pragma once
// Offscreen rendering of the scene and wrist cameras with OSMesa (no display needed).

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "tandem/core/image.hpp"

struct mjData_;

namespace tandem::sim {

class Env;
class Scene;

/// Writes `image` as a PNG file, atomically; throws tandem::Error naming the path on failure.
void write_png(const std::filesystem::path& path, const Image& image);

/// Tiles images (all the same size) into a grid `columns` wide, with a 2-pixel dark border.
[[nodiscard]] Image contact_sheet(const std::vector<Image>& frames, int columns);

/// Renders an Env's cameras ("scene", "wrist") at the scene's image size.
class Renderer {
 public:
  /// Creates the OSMesa context; throws ConfigError when it cannot be created.
  explicit Renderer(const Scene& scene);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// The camera's view of the current state; throws ConfigError for an unknown camera.
  [[nodiscard]] Image render(const Env& env, const std::string& camera);
  /// The camera's view of `data`, a state of `scene`'s model.
  [[nodiscard]] Image render(const Scene& scene, mjData_* data, const std::string& camera);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tandem::sim
