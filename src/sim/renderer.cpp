#include "tandem/sim/renderer.hpp"

#include <GL/osmesa.h>
#include <fmt/format.h>
#include <mujoco/mujoco.h>
#include <png.h>

#include <algorithm>
#include <mutex>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/sim/env.hpp"

namespace tandem::sim {

void write_png(const std::filesystem::path& path, const Image& image) {
  if (image.width < 1 || image.height < 1 ||
      image.pixels.size() != static_cast<std::size_t>(image.width) * image.height * 3) {
    throw Error(
        fmt::format("{}: not a valid {} x {} RGB image", path.string(), image.width, image.height));
  }
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) {
    png_destroy_write_struct(&png, nullptr);
    throw Error(fmt::format("{}: cannot start the PNG encoder", path.string()));
  }
  std::string bytes;
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    throw Error(fmt::format("{}: PNG encoding failed", path.string()));
  }
  png_set_write_fn(
      png, &bytes,
      [](png_structp p, png_bytep data, png_size_t n) {
        static_cast<std::string*>(png_get_io_ptr(p))
            ->append(reinterpret_cast<const char*>(data), n);
      },
      nullptr);
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.width),
               static_cast<png_uint_32>(image.height), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  for (int y = 0; y < image.height; ++y) {
    png_write_row(png, const_cast<png_bytep>(image.pixels.data() +
                                             static_cast<std::size_t>(y) * image.width * 3));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  write_file_atomic(path, bytes);
}

Image contact_sheet(const std::vector<Image>& frames, int columns) {
  if (frames.empty() || columns < 1) return {};
  const int w = frames.front().width;
  const int h = frames.front().height;
  const int rows = (static_cast<int>(frames.size()) + columns - 1) / columns;
  const int cols = std::min<int>(columns, static_cast<int>(frames.size()));
  constexpr int kBorder = 2;
  Image sheet;
  sheet.width = cols * (w + kBorder) + kBorder;
  sheet.height = rows * (h + kBorder) + kBorder;
  sheet.pixels.assign(static_cast<std::size_t>(sheet.width) * sheet.height * 3, 30);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const int ox = kBorder + static_cast<int>(f % static_cast<std::size_t>(cols)) * (w + kBorder);
    const int oy = kBorder + static_cast<int>(f / static_cast<std::size_t>(cols)) * (h + kBorder);
    for (int y = 0; y < h; ++y) {
      std::copy_n(
          frames[f].pixels.begin() + static_cast<std::ptrdiff_t>(y) * w * 3, w * 3,
          sheet.pixels.begin() + (static_cast<std::ptrdiff_t>(oy + y) * sheet.width + ox) * 3);
    }
  }
  return sheet;
}

namespace {

// OSMesa binds a context to the calling thread, and MuJoCo reloads its process-wide table of GL
// functions in every mjr_makeContext: renderers in different threads (the studies run trials side
// by side) are not independent. Every use of GL takes this lock and leaves no context current
// behind, so a context is never current in two threads, nor still bound in a thread after another
// thread destroyed it (a crash inside libOSMesa, now and then, before).
std::mutex& gl_mutex() {
  static std::mutex mutex;
  return mutex;
}

// `context` current in this thread, alone in the process, for the guard's lifetime (when it
// could be bound: see bound() and require()).
class CurrentContext {
 public:
  CurrentContext(OSMesaContext context, std::vector<unsigned char>& buffer, int width, int height)
      : lock_(gl_mutex()),
        bound_(OSMesaMakeCurrent(context, buffer.data(), GL_UNSIGNED_BYTE, width, height)),
        width_(width),
        height_(height) {}
  ~CurrentContext() {
    if (bound_) OSMesaMakeCurrent(nullptr, nullptr, GL_UNSIGNED_BYTE, 0, 0);
  }
  CurrentContext(const CurrentContext&) = delete;
  CurrentContext& operator=(const CurrentContext&) = delete;

  [[nodiscard]] bool bound() const { return bound_; }
  /// Throws ConfigError unless the context is bound.
  void require() const {
    if (!bound_) {
      throw ConfigError(fmt::format(
          "renderer: OSMesa cannot bind its {} x {} context (out of memory?)", width_, height_));
    }
  }

 private:
  std::lock_guard<std::mutex> lock_;
  bool bound_;
  int width_;
  int height_;
};

}  // namespace

struct Renderer::Impl {
  OSMesaContext context = nullptr;
  std::vector<unsigned char> buffer;
  mjvScene scene;
  mjrContext gl;
  mjvOption option;
  int width = 0;
  int height = 0;
};

Renderer::Renderer(const Scene& scene) : impl_(std::make_unique<Impl>()) {
  impl_->width = scene.spec().image_width;
  impl_->height = scene.spec().image_height;
  impl_->buffer.resize(static_cast<std::size_t>(impl_->width) * impl_->height * 4);
  {
    std::lock_guard lock(gl_mutex());
    impl_->context = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
  }
  if (!impl_->context) throw ConfigError("renderer: OSMesaCreateContextExt failed");
  try {
    const CurrentContext current(impl_->context, impl_->buffer, impl_->width, impl_->height);
    current.require();
    mjr_defaultContext(&impl_->gl);
    mjr_makeContext(scene.model(), &impl_->gl, mjFONTSCALE_100);
    mjr_setBuffer(mjFB_OFFSCREEN, &impl_->gl);
  } catch (...) {
    std::lock_guard lock(gl_mutex());
    OSMesaDestroyContext(impl_->context);
    throw;
  }
  mjv_defaultScene(&impl_->scene);
  mjv_makeScene(scene.model(), &impl_->scene, 2000);
  mjv_defaultOption(&impl_->option);
}

Renderer::~Renderer() {
  mjv_freeScene(&impl_->scene);
  {
    // MuJoCo frees its GL objects in the current context; should it not bind, the context's
    // destruction frees them anyway
    const CurrentContext current(impl_->context, impl_->buffer, impl_->width, impl_->height);
    if (current.bound()) mjr_freeContext(&impl_->gl);
  }
  std::lock_guard lock(gl_mutex());
  OSMesaDestroyContext(impl_->context);
}

Image Renderer::render(const Env& env, const std::string& camera) {
  return render(env.scene(), env.data(), camera);
}

Image Renderer::render(const Scene& scene, mjData* data, const std::string& camera) {
  View view;
  view.camera = camera;
  return draw(scene, data, view);
}

Image Renderer::render(const Env& env, const View& view) {
  return draw(env.scene(), env.data(), view);
}

namespace {

void add_marker(mjvScene& scene, const Marker& marker) {
  mjvGeom* g = &scene.geoms[scene.ngeom++];
  const mjtNum size[3] = {marker.radius, marker.radius, marker.radius};
  const mjtNum from[3] = {marker.from.x(), marker.from.y(), marker.from.z()};
  mjv_initGeom(g, mjGEOM_SPHERE, size, from, nullptr, marker.rgba.data());
  if (marker.shape == Marker::Shape::kSegment) {
    mjv_makeConnector(g, mjGEOM_CAPSULE, marker.radius, marker.from.x(), marker.from.y(),
                      marker.from.z(), marker.to.x(), marker.to.y(), marker.to.z());
  }
  g->category = mjCAT_DECOR;
}

}  // namespace

Image Renderer::draw(const Scene& scene, mjData* data, const View& view) {
  const mjModel* m = scene.model();
  const int id = mj_name2id(m, mjOBJ_CAMERA, view.camera.c_str());
  if (id < 0 && !view.free) {
    throw ConfigError(fmt::format("renderer: no camera '{}' (cameras: scene, wrist)", view.camera));
  }
  const int width = view.width > 0 ? view.width : impl_->width;
  const int height = view.height > 0 ? view.height : impl_->height;
  if (width > m->vis.global.offwidth || height > m->vis.global.offheight || view.width < 0 ||
      view.height < 0) {
    throw ConfigError(fmt::format("renderer: a view of {} x {} pixels; at most {} x {}", width,
                                  height, m->vis.global.offwidth, m->vis.global.offheight));
  }
  mjvCamera cam;
  mjv_defaultCamera(&cam);
  if (view.free) {
    cam.type = mjCAMERA_FREE;
    for (int i = 0; i < 3; ++i) cam.lookat[i] = view.free->lookat[i];
    cam.distance = view.free->distance;
    cam.azimuth = view.free->azimuth;
    cam.elevation = view.free->elevation;
  } else {
    cam.type = mjCAMERA_FIXED;
    cam.fixedcamid = id;
  }
  mjv_updateScene(m, data, &impl_->option, nullptr, &cam, mjCAT_ALL, &impl_->scene);
  if (impl_->scene.ngeom + static_cast<int>(view.markers.size()) > impl_->scene.maxgeom) {
    throw ConfigError(fmt::format("renderer: {} markers; the scene has room for {}",
                                  view.markers.size(), impl_->scene.maxgeom - impl_->scene.ngeom));
  }
  for (const Marker& marker : view.markers) add_marker(impl_->scene, marker);
  const mjrRect viewport = {0, 0, width, height};
  Image image;
  image.width = width;
  image.height = height;
  std::vector<unsigned char> flipped(static_cast<std::size_t>(image.width) * image.height * 3);
  {
    const CurrentContext current(impl_->context, impl_->buffer, impl_->width, impl_->height);
    current.require();
    mjr_render(viewport, &impl_->scene, &impl_->gl);
    if (!view.caption.empty()) {
      mjr_overlay(mjFONT_NORMAL, mjGRID_TOPLEFT, viewport, view.caption.c_str(), nullptr,
                  &impl_->gl);
    }
    mjr_readPixels(flipped.data(), nullptr, viewport, &impl_->gl);
  }
  // OpenGL reads bottom-up
  image.pixels.resize(flipped.size());
  const std::size_t row = static_cast<std::size_t>(image.width) * 3;
  for (int y = 0; y < image.height; ++y) {
    std::copy_n(flipped.begin() + static_cast<std::ptrdiff_t>((image.height - 1 - y) * row), row,
                image.pixels.begin() + static_cast<std::ptrdiff_t>(y * row));
  }
  return image;
}

}  // namespace tandem::sim
