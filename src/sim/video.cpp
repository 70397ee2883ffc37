#include "tandem/sim/video.hpp"

#include <fmt/format.h>

#include <cstring>
#include <string>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

namespace tandem::sim {

namespace {

std::string av_message(int code) {
  char text[AV_ERROR_MAX_STRING_SIZE] = {};
  av_strerror(code, text, sizeof(text));
  return text;
}

// The muxer writes into memory (seekable, so the WebM gets its duration and cues) and the file
// is written in one atomic step at the end.
struct MemoryFile {
  std::string bytes;
  std::int64_t position = 0;

  static int write(void* opaque, std::uint8_t* data, int size) {
    auto* f = static_cast<MemoryFile*>(opaque);
    const auto end = static_cast<std::size_t>(f->position) + static_cast<std::size_t>(size);
    if (end > f->bytes.size()) f->bytes.resize(end);
    std::memcpy(f->bytes.data() + f->position, data, static_cast<std::size_t>(size));
    f->position += size;
    return size;
  }

  static std::int64_t seek(void* opaque, std::int64_t offset, int whence) {
    auto* f = static_cast<MemoryFile*>(opaque);
    const auto size = static_cast<std::int64_t>(f->bytes.size());
    std::int64_t target = 0;
    switch (whence & ~AVSEEK_FORCE) {
      case AVSEEK_SIZE:
        return size;
      case SEEK_SET:
        target = offset;
        break;
      case SEEK_CUR:
        target = f->position + offset;
        break;
      case SEEK_END:
        target = size + offset;
        break;
      default:
        return AVERROR(EINVAL);
    }
    if (target < 0) return AVERROR(EINVAL);
    f->position = target;
    return target;
  }
};

}  // namespace

struct WebmWriter::Impl {
  std::filesystem::path path;
  int width = 0;
  int height = 0;
  int frames = 0;
  bool finished = false;
  MemoryFile file;
  AVFormatContext* format = nullptr;
  AVIOContext* io = nullptr;
  AVCodecContext* codec = nullptr;
  AVStream* stream = nullptr;
  SwsContext* scale = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;

  [[noreturn]] void fail(const std::string& what, int code) const {
    throw Error(fmt::format("{}: {}: {}", path.string(), what, av_message(code)));
  }

  void check(int code, const char* what) const {
    if (code < 0) fail(what, code);
  }

  // sends `input` (nullptr: end of stream) and muxes every packet the encoder has ready
  void encode(const AVFrame* input) {
    check(avcodec_send_frame(codec, input), "the VP9 encoder refused a frame");
    while (true) {
      const int got = avcodec_receive_packet(codec, packet);
      if (got == AVERROR(EAGAIN) || got == AVERROR_EOF) return;
      check(got, "VP9 encoding failed");
      // each frame shows for 1 / fps, so the file lasts frames / fps (not up to the last start)
      if (packet->duration == 0) packet->duration = 1;
      av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      check(av_interleaved_write_frame(format, packet), "writing a WebM packet failed");
    }
  }

  ~Impl() {
    av_packet_free(&packet);
    av_frame_free(&frame);
    sws_freeContext(scale);
    avcodec_free_context(&codec);
    if (format) avformat_free_context(format);
    if (io) {
      av_freep(&io->buffer);
      avio_context_free(&io);
    }
  }
};

WebmWriter::WebmWriter(std::filesystem::path path, int width, int height, int fps)
    : impl_(std::make_unique<Impl>()) {
  Impl& v = *impl_;
  v.path = std::move(path);
  if (width < 2 || height < 2 || width % 2 != 0 || height % 2 != 0) {
    throw ConfigError(
        fmt::format("{}: a video's width and height must be even and >= 2, got {} x {}",
                    v.path.string(), width, height));
  }
  if (fps < 1 || fps > 120) {
    throw ConfigError(fmt::format("{}: a video's frame rate must be in 1..120 fps, got {}",
                                  v.path.string(), fps));
  }
  v.width = width;
  v.height = height;
  av_log_set_level(AV_LOG_ERROR);  // libvpx announces its version on every open
  v.check(avformat_alloc_output_context2(&v.format, nullptr, "webm", nullptr),
          "no WebM muxer in this libavformat");
  constexpr int kBuffer = 1 << 16;
  auto* buffer = static_cast<unsigned char*>(av_malloc(kBuffer));
  v.io = avio_alloc_context(buffer, kBuffer, 1, &v.file, nullptr, &MemoryFile::write,
                            &MemoryFile::seek);
  if (!v.io) {
    av_free(buffer);
    throw Error(fmt::format("{}: cannot allocate the WebM output", v.path.string()));
  }
  v.format->pb = v.io;
  v.format->flags |= AVFMT_FLAG_CUSTOM_IO;

  const AVCodec* vp9 = avcodec_find_encoder(AV_CODEC_ID_VP9);
  if (!vp9) {
    throw Error(
        fmt::format("{}: this libavcodec has no VP9 encoder (Debian's is built with "
                    "libvpx; run scripts/install-deps)",
                    v.path.string()));
  }
  v.codec = avcodec_alloc_context3(vp9);
  v.codec->width = width;
  v.codec->height = height;
  v.codec->pix_fmt = AV_PIX_FMT_YUV420P;
  v.codec->time_base = AVRational{1, fps};
  v.codec->framerate = AVRational{fps, 1};
  v.codec->gop_size = 2 * fps;
  v.codec->color_range = AVCOL_RANGE_MPEG;
  v.codec->colorspace = AVCOL_SPC_BT470BG;  // what swscale's default RGB -> YUV matrix is
  v.codec->bit_rate = 0;                    // constant quality (crf) instead
  if (v.format->oformat->flags & AVFMT_GLOBALHEADER) v.codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  // crf 30 keeps the thin particle paths legible; cpu-used 5 encodes a 640 x 240 frame in a few
  // ms on this machine
  av_opt_set(v.codec->priv_data, "crf", "30", 0);
  av_opt_set(v.codec->priv_data, "deadline", "good", 0);
  av_opt_set(v.codec->priv_data, "cpu-used", "5", 0);
  av_opt_set_int(v.codec->priv_data, "row-mt", 1, 0);
  v.check(avcodec_open2(v.codec, vp9, nullptr), "cannot open the VP9 encoder");
  v.stream = avformat_new_stream(v.format, nullptr);
  if (!v.stream) throw Error(fmt::format("{}: cannot add a video stream", v.path.string()));
  v.stream->time_base = v.codec->time_base;
  v.check(avcodec_parameters_from_context(v.stream->codecpar, v.codec),
          "cannot describe the video stream");
  v.check(avformat_write_header(v.format, nullptr), "cannot write the WebM header");

  v.scale = sws_getContext(width, height, AV_PIX_FMT_RGB24, width, height, AV_PIX_FMT_YUV420P,
                           SWS_BICUBIC, nullptr, nullptr, nullptr);
  v.frame = av_frame_alloc();
  v.packet = av_packet_alloc();
  if (!v.scale || !v.frame || !v.packet)
    throw Error(fmt::format("{}: cannot allocate the video frame buffers", v.path.string()));
  v.frame->format = AV_PIX_FMT_YUV420P;
  v.frame->width = width;
  v.frame->height = height;
  v.check(av_frame_get_buffer(v.frame, 0), "cannot allocate a video frame");
}

WebmWriter::~WebmWriter() = default;

int WebmWriter::frames() const { return impl_->frames; }

void WebmWriter::add(const Image& image) {
  Impl& v = *impl_;
  if (v.finished) throw Error(fmt::format("{}: the video is already finished", v.path.string()));
  if (image.width != v.width || image.height != v.height ||
      image.pixels.size() != static_cast<std::size_t>(v.width) * v.height * 3) {
    throw DataError(fmt::format("{}: frame {} is {} x {} RGB ({} bytes); the video is {} x {}",
                                v.path.string(), v.frames, image.width, image.height,
                                image.pixels.size(), v.width, v.height));
  }
  v.check(av_frame_make_writable(v.frame), "cannot reuse the video frame");
  const std::uint8_t* source[1] = {image.pixels.data()};
  const int stride[1] = {3 * v.width};
  sws_scale(v.scale, source, stride, 0, v.height, v.frame->data, v.frame->linesize);
  v.frame->pts = v.frames++;
  v.encode(v.frame);
}

void WebmWriter::finish() {
  Impl& v = *impl_;
  if (v.finished) throw Error(fmt::format("{}: the video is already finished", v.path.string()));
  if (v.frames == 0)
    throw Error(fmt::format("{}: a video needs at least one frame", v.path.string()));
  v.finished = true;
  v.encode(nullptr);
  v.check(av_write_trailer(v.format), "cannot finish the WebM file");
  avio_flush(v.io);
  write_file_atomic(v.path, v.file.bytes);
}

}  // namespace tandem::sim
