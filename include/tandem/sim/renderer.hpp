#pragma once
// Offscreen rendering of the scene and wrist cameras with OSMesa (no display needed).

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "tandem/core/image.hpp"
#include "tandem/sim/scene.hpp"

struct mjData_;

namespace tandem::sim {

class Env;
class Scene;

/// Writes `image` as a PNG file, atomically; throws tandem::Error naming the path on failure.
void write_png(const std::filesystem::path& path, const Image& image);

/// Tiles images (all the same size) into a grid `columns` wide, with a 2-pixel dark border.
[[nodiscard]] Image contact_sheet(const std::vector<Image>& frames, int columns);

/// A shape drawn into a rendered view that is not part of the model: a chunk's path, a basin.
struct Marker {
  enum class Shape { kSphere, kSegment };
  Shape shape = Shape::kSphere;
  Eigen::Vector3d from = Eigen::Vector3d::Zero();  ///< the sphere's centre or the segment's start
  Eigen::Vector3d to = Eigen::Vector3d::Zero();    ///< the segment's end (m)
  double radius = 0.005;  ///< the sphere's radius or the segment's half-thickness (m)
  std::array<float, 4> rgba{1.0F, 1.0F, 1.0F, 1.0F};
};

/// A camera that is not in the model, aimed at a point (MuJoCo's free camera).
struct FreeCamera {
  Eigen::Vector3d lookat = Eigen::Vector3d::Zero();  ///< m
  double distance = 0.6;                             ///< m from lookat
  double azimuth = 180.0;    ///< degrees about z; 180 looks along -x, as the scene camera
  double elevation = -25.0;  ///< degrees; negative looks down
};

/// One picture of a camera: its size, markers drawn into the scene and a caption.
struct View {
  std::string camera = "scene";  ///< a camera of the model, unless `free` is set
  std::optional<FreeCamera> free;
  int width = 0;  ///< pixels, at most kMaxViewWidth x kMaxViewHeight; 0: the camera images' size
  int height = 0;
  std::vector<Marker> markers;
  std::string caption;  ///< drawn at the top left; empty: none
};

/// Renders an Env's cameras ("scene", "wrist"), at the scene's image size unless a View says.
/// Renderers in different threads take turns on one process-wide GL lock and leave no context
/// current; one Renderer draws in one thread at a time.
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
  /// `view` of the current state. Throws ConfigError for an unknown camera, a size beyond the
  /// offscreen buffer or more markers than the scene has room for.
  [[nodiscard]] Image render(const Env& env, const View& view);

 private:
  [[nodiscard]] Image draw(const Scene& scene, mjData_* data, const View& view);

  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace tandem::sim
