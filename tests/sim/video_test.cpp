// WebM videos decoded again with libavformat / libavcodec (Chromium decodes the study's video in
// tests/study), and the renderer's views: markers, free cameras, captions and sizes.

#include "tandem/sim/video.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/sim/env.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libswscale/swscale.h>
}

namespace tandem::sim {
namespace {

namespace fs = std::filesystem;

// a gradient with a bright square that moves 3 pixels per frame
Image pattern(int width, int height, int frame) {
  Image image;
  image.width = width;
  image.height = height;
  image.pixels.resize(static_cast<std::size_t>(width) * height * 3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      unsigned char* p = &image.pixels[(static_cast<std::size_t>(y) * width + x) * 3];
      const bool square = x >= 3 * frame && x < 3 * frame + 16 && y >= 10 && y < 26;
      p[0] = static_cast<unsigned char>(square ? 240 : 4 * x);
      p[1] = static_cast<unsigned char>(square ? 220 : 4 * y);
      p[2] = static_cast<unsigned char>(square ? 30 : 128);
    }
  }
  return image;
}

struct Decoded {
  int width = 0;
  int height = 0;
  double fps = 0.0;
  double duration_s = 0.0;
  std::vector<Image> frames;
};

Decoded decode(const fs::path& path) {
  Decoded out;
  AVFormatContext* format = nullptr;
  if (avformat_open_input(&format, path.c_str(), nullptr, nullptr) < 0) return out;
  avformat_find_stream_info(format, nullptr);
  const AVCodec* codec = nullptr;
  const int stream = av_find_best_stream(format, AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
  AVCodecContext* context = avcodec_alloc_context3(codec);
  avcodec_parameters_to_context(context, format->streams[stream]->codecpar);
  avcodec_open2(context, codec, nullptr);
  out.fps = av_q2d(format->streams[stream]->avg_frame_rate);
  out.duration_s = static_cast<double>(format->duration) / AV_TIME_BASE;
  AVPacket* packet = av_packet_alloc();
  AVFrame* frame = av_frame_alloc();
  SwsContext* scale = nullptr;
  const auto drain = [&] {
    while (avcodec_receive_frame(context, frame) == 0) {
      out.width = frame->width;
      out.height = frame->height;
      scale = sws_getCachedContext(
          scale, frame->width, frame->height, static_cast<AVPixelFormat>(frame->format),
          frame->width, frame->height, AV_PIX_FMT_RGB24, SWS_BICUBIC, nullptr, nullptr, nullptr);
      Image rgb;
      rgb.width = frame->width;
      rgb.height = frame->height;
      rgb.pixels.resize(static_cast<std::size_t>(rgb.width) * rgb.height * 3);
      std::uint8_t* planes[1] = {rgb.pixels.data()};
      const int stride[1] = {3 * rgb.width};
      sws_scale(scale, frame->data, frame->linesize, 0, frame->height, planes, stride);
      out.frames.push_back(std::move(rgb));
    }
  };
  while (av_read_frame(format, packet) >= 0) {
    if (packet->stream_index == stream) avcodec_send_packet(context, packet);
    av_packet_unref(packet);
    drain();
  }
  avcodec_send_packet(context, nullptr);
  drain();
  sws_freeContext(scale);
  av_frame_free(&frame);
  av_packet_free(&packet);
  avcodec_free_context(&context);
  avformat_close_input(&format);
  return out;
}

double psnr(const Image& a, const Image& b) {
  double sum = 0.0;
  for (std::size_t i = 0; i < a.pixels.size(); ++i) {
    const double d = double(a.pixels[i]) - double(b.pixels[i]);
    sum += d * d;
  }
  return 10.0 * std::log10(255.0 * 255.0 / (sum / static_cast<double>(a.pixels.size())));
}

TEST(WebmWriter, DecodesBackToTheFramesItWasGiven) {
  const fs::path path = fs::path(test::temp_dir()) / "pattern.webm";
  WebmWriter video(path, 64, 48, 10);
  for (int f = 0; f < 12; ++f) video.add(pattern(64, 48, f));
  EXPECT_EQ(video.frames(), 12);
  EXPECT_FALSE(fs::exists(path));  // nothing is written before finish()
  video.finish();
  const Decoded back = decode(path);
  EXPECT_EQ(back.width, 64);
  EXPECT_EQ(back.height, 48);
  EXPECT_NEAR(back.fps, 10.0, 1e-9);
  EXPECT_NEAR(back.duration_s, 1.2, 0.005);  // 12 frames of 0.1 s
  ASSERT_EQ(back.frames.size(), 12U);
  for (int f = 0; f < 12; ++f) {
    // lossy, but the moving square must be where it was: the frame matches its own pattern far
    // better than the next frame's
    const double own = psnr(back.frames[f], pattern(64, 48, f));
    EXPECT_GT(own, 25.0) << "frame " << f;  // measured 27-31 dB (crf 30, 4:2:0 chroma)
    EXPECT_GT(own, psnr(back.frames[f], pattern(64, 48, (f + 4) % 12)) + 5.0) << "frame " << f;
  }
}

TEST(WebmWriter, RefusesBadSizesFramesAndOrder) {
  const fs::path dir(test::temp_dir());
  EXPECT_THROW(WebmWriter(dir / "odd.webm", 63, 48, 10), ConfigError);
  EXPECT_THROW(WebmWriter(dir / "slow.webm", 64, 48, 0), ConfigError);
  WebmWriter video(dir / "v.webm", 64, 48, 10);
  EXPECT_THROW(video.finish(), Error);  // no frame yet
  EXPECT_THROW(video.add(pattern(32, 48, 0)), DataError);
  video.add(pattern(64, 48, 0));
  video.finish();
  EXPECT_TRUE(fs::exists(dir / "v.webm"));
  EXPECT_THROW(video.add(pattern(64, 48, 1)), Error);
  EXPECT_THROW(video.finish(), Error);
}

// pixels of pure magenta, which nothing in the scene is
int magenta_pixels(const Image& image) {
  int n = 0;
  for (std::size_t i = 0; i < image.pixels.size(); i += 3) {
    if (image.pixels[i] > 200 && image.pixels[i + 1] < 60 && image.pixels[i + 2] > 200) ++n;
  }
  return n;
}

TEST(Renderer, DrawsMarkersFromFreeCamerasWithCaptionsAtTheViewsSize) {
  Env env(EnvOptions{});
  const Observation o = env.reset(0);
  Renderer renderer(env.scene());
  View view;
  view.width = 200;
  view.height = 150;
  const Image plain = renderer.render(env, view);
  ASSERT_EQ(plain.width, 200);
  ASSERT_EQ(plain.height, 150);
  ASSERT_EQ(plain.pixels.size(), 200U * 150U * 3U);
  EXPECT_EQ(magenta_pixels(plain), 0);
  // a magenta ball of 3 cm at the tool centre point and a segment from it, 10 cm to the side
  Marker ball;
  ball.from = o.robot.pose.position;
  ball.radius = 0.03;
  ball.rgba = {1.0F, 0.0F, 1.0F, 1.0F};
  Marker segment = ball;
  segment.shape = Marker::Shape::kSegment;
  segment.to = ball.from + Eigen::Vector3d(0.0, 0.1, 0.0);
  segment.radius = 0.01;
  view.markers = {ball};
  const int with_ball = magenta_pixels(renderer.render(env, view));
  view.markers = {ball, segment};
  const int with_both = magenta_pixels(renderer.render(env, view));
  EXPECT_GT(with_ball, 20);
  EXPECT_GT(with_both, with_ball + 10);
  // seen from 30 cm, the ball fills much more of the picture
  view.markers = {ball};
  view.free = FreeCamera{ball.from, 0.3, 150.0, -40.0};
  EXPECT_GT(magenta_pixels(renderer.render(env, view)), 4 * with_ball);
  // a caption changes the top-left corner only
  view.markers.clear();
  const Image bare = renderer.render(env, view);
  view.caption = "unsteered";
  const Image captioned = renderer.render(env, view);
  int changed_top = 0, changed_bottom = 0;
  for (int y = 0; y < 150; ++y) {
    for (int x = 0; x < 200; ++x) {
      const std::size_t i = (static_cast<std::size_t>(y) * 200 + x) * 3;
      if (bare.pixels[i] != captioned.pixels[i]) ++(y < 30 ? changed_top : changed_bottom);
    }
  }
  EXPECT_GT(changed_top, 20);
  EXPECT_EQ(changed_bottom, 0);
  // the camera images keep the scene's size
  EXPECT_EQ(renderer.render(env.scene(), env.data(), "scene").width, 96);

  view.width = kMaxViewWidth + 2;
  EXPECT_THROW((void)renderer.render(env, view), ConfigError);
  view.width = 200;
  view.free.reset();
  view.camera = "ceiling";
  EXPECT_THROW((void)renderer.render(env, view), ConfigError);
  view.camera = "scene";
  view.markers.assign(5000, ball);
  EXPECT_THROW((void)renderer.render(env, view), ConfigError);
}

}  // namespace
}  // namespace tandem::sim
