// AvReader (see av_reader.hpp): FFmpeg demux + decode.
#include "av_reader.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fmt/format.h>

#include "av_error.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/channel_layout.h>
#include <libavutil/opt.h>
#include <libswresample/swresample.h>
#include <libswscale/swscale.h>
}

namespace moodflow::media {
namespace {
constexpr AVRational kMicros{1, 1000000};
}  // namespace

struct AvReader::Impl {
  std::string path;
  AvOptions opt;
  AvInfo info;
  AVFormatContext* fmt = nullptr;
  AVCodecContext* vdec = nullptr;
  AVCodecContext* adec = nullptr;
  int vstream = -1, astream = -1;
  AVPacket* pkt = nullptr;
  AVFrame* frame = nullptr;
  SwsContext* sws = nullptr;
  SwrContext* swr = nullptr;
  std::int64_t start_us = 0;  // the container's start time
  bool eof = false;
  AVCodecContext* pending = nullptr;  // decoder that may have frames ready
  bool vdone = false, adone = false;
  std::int64_t audio_samples = 0;           // output sample frames so far
  double in_time_us = 0;                    // duration of the audio decoded so far (µs, at each frame's own rate)
  AVChannelLayout swr_layout{};             // what `swr` converts from (a stream may change it mid-file)
  int swr_rate = 0, swr_format = -1;
  double clock_offset = 0, clock_checked = 0, clock_max = 0;
  double clock_lo = 1e300, clock_hi = -1e300;
  double ls_n = 0, ls_t = 0, ls_tt = 0, ls_o = 0, ls_to = 0;  // least-squares sums of offset over time
  Timestamp audio_start = ts::kUnset;       // media time of the first audio sample
  Timestamp last_video = ts::kUnset;
  int out_rate = 0, out_channels = 0;

  std::uint8_t* scratch = nullptr;
  int scratch_stride = 0, scratch_h = 0;

  ~Impl() {
    av_freep(&scratch);
    sws_freeContext(sws);
    swr_free(&swr);
    av_channel_layout_uninit(&swr_layout);
    av_frame_free(&frame);
    av_packet_free(&pkt);
    avcodec_free_context(&vdec);
    avcodec_free_context(&adec);
    if (fmt) avformat_close_input(&fmt);
  }

  Status open_decoder(int stream, AVCodecContext** ctx, std::string& name) {
    const AVCodecParameters* par = fmt->streams[stream]->codecpar;
    const AVCodec* codec = avcodec_find_decoder(par->codec_id);
    name = avcodec_get_name(par->codec_id);
    if (codec == nullptr) return invalid_argument(fmt::format("{}: unsupported codec '{}' (FFmpeg has no decoder)", path, name));
    *ctx = avcodec_alloc_context3(codec);
    if (*ctx == nullptr) return internal_error("out of memory");
    int err = avcodec_parameters_to_context(*ctx, par);
    if (err >= 0) {
      (*ctx)->thread_count = 1;  // one core per node: the graph parallelises across nodes
      (*ctx)->pkt_timebase = fmt->streams[stream]->time_base;
      err = avcodec_open2(*ctx, codec, nullptr);
    }
    if (err < 0) return invalid_argument(fmt::format("{}: cannot open the {} decoder: {}", path, name, av_error(err)));
    return Status::ok();
  }

  Timestamp now_us(std::int64_t pts, AVRational tb) const {
    if (pts == AV_NOPTS_VALUE) return ts::kUnset;
    return av_rescale_q(pts, tb, kMicros) - start_us;
  }

  Status convert_video(VideoFrame& out) {
    const int w = opt.width > 0 ? opt.width : frame->width;
    const int h = opt.height > 0 ? opt.height : frame->height;
    const AVPixelFormat dst = opt.format == PixelFormat::kGray8 ? AV_PIX_FMT_GRAY8
                              : opt.format == PixelFormat::kRgb8 ? AV_PIX_FMT_RGB24
                                                                 : AV_PIX_FMT_BGR24;
    sws = sws_getCachedContext(sws, frame->width, frame->height, static_cast<AVPixelFormat>(frame->format), w, h, dst,
                               SWS_BILINEAR, nullptr, nullptr, nullptr);
    if (sws == nullptr) return internal_error(fmt::format("{}: cannot convert video frames to BGR", path));
    out.width = w;
    out.height = h;
    out.format = opt.format;
    out.stride = w * channels_of(opt.format);
    out.pixels.resize(static_cast<std::size_t>(out.stride) * static_cast<std::size_t>(h));
    // libswscale's SIMD paths may write past the end of a row whose length is not a multiple of their
    // vector width: convert into an aligned, padded buffer, then copy the rows out tight.
    const int padded = (out.stride + 63) / 64 * 64;
    if (scratch_stride != padded || scratch_h != h) {
      av_freep(&scratch);
      scratch = static_cast<std::uint8_t*>(av_malloc(static_cast<std::size_t>(padded) * static_cast<std::size_t>(h + 1) + 64));
      if (scratch == nullptr) return internal_error("out of memory");
      scratch_stride = padded;
      scratch_h = h;
    }
    std::uint8_t* dst_data[4] = {scratch, nullptr, nullptr, nullptr};
    int dst_stride[4] = {padded, 0, 0, 0};
    sws_scale(sws, frame->data, frame->linesize, 0, frame->height, dst_data, dst_stride);
    for (int y = 0; y < h; ++y) {
      std::memcpy(out.pixels.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(out.stride),
                  scratch + static_cast<std::size_t>(y) * static_cast<std::size_t>(padded), static_cast<std::size_t>(out.stride));
    }
    return Status::ok();
  }

  Status convert_audio(std::vector<float>& out, std::int64_t& first, Timestamp& t) {
    if (frame->sample_rate <= 0 || frame->ch_layout.nb_channels <= 0) {
      return data_loss(fmt::format("{}: an audio frame without a sample rate or channels", path));
    }
    // A stream may change its channel layout, rate or sample format mid-file (concatenated MP3s, a stereo/mono
    // switch): convert each frame with a converter set up for it, draining the previous one's buffered samples.
    const bool changed = swr != nullptr && (av_channel_layout_compare(&swr_layout, &frame->ch_layout) != 0 || swr_rate != frame->sample_rate ||
                                            swr_format != frame->format);
    std::vector<float> drained;
    if (changed) {
      const int cap = swr_get_out_samples(swr, 0);
      drained.resize(static_cast<std::size_t>(std::max(cap, 0)) * static_cast<std::size_t>(out_channels));
      std::uint8_t* dst[1] = {reinterpret_cast<std::uint8_t*>(drained.data())};
      const int n = cap > 0 ? swr_convert(swr, dst, cap, nullptr, 0) : 0;
      drained.resize(static_cast<std::size_t>(std::max(n, 0)) * static_cast<std::size_t>(out_channels));
      swr_free(&swr);
    }
    if (swr == nullptr) {
      AVChannelLayout out_layout;
      av_channel_layout_default(&out_layout, out_channels);
      const int err = swr_alloc_set_opts2(&swr, &out_layout, AV_SAMPLE_FMT_FLT, out_rate, &frame->ch_layout,
                                          static_cast<AVSampleFormat>(frame->format), frame->sample_rate, 0, nullptr);
      av_channel_layout_uninit(&out_layout);
      if (err < 0 || swr_init(swr) < 0) return internal_error(fmt::format("{}: cannot set up audio conversion", path));
      av_channel_layout_uninit(&swr_layout);
      if (av_channel_layout_copy(&swr_layout, &frame->ch_layout) < 0) return internal_error("out of memory");
      swr_rate = frame->sample_rate;
      swr_format = frame->format;
    }
    const Timestamp pts = now_us(frame->best_effort_timestamp, fmt->streams[astream]->time_base);
    if (audio_start == ts::kUnset) audio_start = pts == ts::kUnset ? 0 : pts;
    if (pts != ts::kUnset) {
      // Where this frame's first output sample sits by sample count (input-rate samples before it).
      const double by_count = static_cast<double>(audio_start) + in_time_us;
      clock_offset = static_cast<double>(pts) - by_count;
      clock_checked = static_cast<double>(pts) * 1e-6;
      ls_n += 1;
      ls_t += clock_checked;
      ls_tt += clock_checked * clock_checked;
      ls_o += clock_offset;
      ls_to += clock_checked * clock_offset;
      clock_max = std::max(clock_max, std::fabs(clock_offset));
      if (ls_n > 0) {  // after the first frame, which may carry an encoder's priming samples
        clock_lo = std::min(clock_lo, clock_offset);
        clock_hi = std::max(clock_hi, clock_offset);
      }
    }
    in_time_us += static_cast<double>(frame->nb_samples) * 1e6 / frame->sample_rate;
    const int cap = swr_get_out_samples(swr, frame->nb_samples);
    out.resize(drained.size() + static_cast<std::size_t>(std::max(cap, 0)) * static_cast<std::size_t>(out_channels));
    std::copy(drained.begin(), drained.end(), out.begin());
    std::uint8_t* dst[1] = {reinterpret_cast<std::uint8_t*>(out.data() + drained.size())};
    const int n = swr_convert(swr, dst, cap, const_cast<const std::uint8_t**>(frame->extended_data), frame->nb_samples);
    if (n < 0) return data_loss(fmt::format("{}: audio conversion failed: {}", path, av_error(n)));
    out.resize(drained.size() + static_cast<std::size_t>(n) * static_cast<std::size_t>(out_channels));
    const int produced = static_cast<int>(out.size() / static_cast<std::size_t>(out_channels));
    for (std::size_t i = 0; i < out.size(); ++i) {
      if (!std::isfinite(out[i])) {
        return data_loss(fmt::format("{}: a non-finite audio sample (NaN or inf) at t={:.3f} s", path,
                                     ts::to_seconds(audio_start) + static_cast<double>(audio_samples + static_cast<std::int64_t>(i) / out_channels) / out_rate));
      }
    }
    first = audio_samples;
    t = audio_start + static_cast<Timestamp>(std::llround(static_cast<double>(audio_samples) * 1e6 / out_rate));
    audio_samples += produced;
    return Status::ok();
  }
};

AvReader::AvReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
AvReader::~AvReader() = default;
const AvInfo& AvReader::info() const noexcept { return impl_->info; }
double AvReader::audio_drift_ms_per_hour() const noexcept {
  const Impl& m = *impl_;
  const double den = m.ls_n * m.ls_tt - m.ls_t * m.ls_t;
  return den > 0 ? (m.ls_n * m.ls_to - m.ls_t * m.ls_o) / den / 1000.0 * 3600.0 : 0.0;  // µs/s -> ms/hour
}
std::string AvReader::truncation_note() const {
  const Impl& m = *impl_;
  const double total = m.info.duration_s;
  double end = m.last_video == ts::kUnset ? 0.0 : ts::to_seconds(m.last_video);
  if (m.audio_start != ts::kUnset && m.out_rate > 0)
    end = std::max(end, ts::to_seconds(m.audio_start) + static_cast<double>(m.audio_samples) / m.out_rate);
  if (total <= 0 || end >= total - std::max(0.5, 0.05 * total)) return {};
  return fmt::format("{}: the streams end at t={:.3f} s, the container says {:.3f} s: the file may be truncated", m.path, end, total);
}
double AvReader::audio_clock_max_offset_us() const noexcept { return impl_->clock_max; }
double AvReader::audio_clock_range_us() const noexcept {
  return impl_->clock_hi >= impl_->clock_lo ? impl_->clock_hi - impl_->clock_lo : 0.0;
}

Result<std::unique_ptr<AvReader>> AvReader::open(const std::string& path, const AvOptions& opt) {
  av_log_set_level(AV_LOG_QUIET);  // problems come back as Status values naming the file
  auto m = std::make_unique<Impl>();
  m->path = path;
  m->opt = opt;
  int err = avformat_open_input(&m->fmt, path.c_str(), nullptr, nullptr);
  if (err < 0) {
    return err == AVERROR(ENOENT) ? not_found(fmt::format("{}: no such file", path))
                                  : io_error(fmt::format("{}: cannot open: {}", path, av_error(err)));
  }
  err = avformat_find_stream_info(m->fmt, nullptr);
  if (err < 0) return data_loss(fmt::format("{}: cannot read stream information: {}", path, av_error(err)));
  m->start_us = m->fmt->start_time == AV_NOPTS_VALUE ? 0 : m->fmt->start_time;  // AV_TIME_BASE is µs
  m->info.duration_s = m->fmt->duration == AV_NOPTS_VALUE ? 0.0 : static_cast<double>(m->fmt->duration) / AV_TIME_BASE;
  m->vstream = av_find_best_stream(m->fmt, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  m->astream = av_find_best_stream(m->fmt, AVMEDIA_TYPE_AUDIO, -1, -1, nullptr, 0);
  m->info.has_video = m->vstream >= 0;
  m->info.has_audio = m->astream >= 0;
  if (opt.video && m->vstream < 0) return invalid_argument(fmt::format("{}: the file has no video stream", path));
  if (opt.audio && m->astream < 0) return invalid_argument(fmt::format("{}: the file has no audio stream", path));
  if (opt.video) {
    if (Status s = m->open_decoder(m->vstream, &m->vdec, m->info.video_codec); !s.is_ok()) return s;
    m->info.width = m->vdec->width;
    m->info.height = m->vdec->height;
    const AVRational fr = m->fmt->streams[m->vstream]->avg_frame_rate;
    m->info.fps = fr.den ? av_q2d(fr) : 0.0;
  } else {
    m->vdone = true;
  }
  if (opt.audio) {
    if (Status s = m->open_decoder(m->astream, &m->adec, m->info.audio_codec); !s.is_ok()) return s;
    m->info.audio_rate = m->adec->sample_rate;
    m->info.audio_channels = m->adec->ch_layout.nb_channels;
    m->info.audio_tick_us = av_q2d(m->fmt->streams[m->astream]->time_base) * 1e6;
    m->out_rate = opt.audio_rate > 0 ? opt.audio_rate : m->adec->sample_rate;
    m->out_channels = opt.audio_channels > 0 ? opt.audio_channels : m->adec->ch_layout.nb_channels;
  } else {
    m->adone = true;
  }
  m->pkt = av_packet_alloc();
  m->frame = av_frame_alloc();
  if (!m->pkt || !m->frame) return internal_error("out of memory");
  return std::unique_ptr<AvReader>(new AvReader(std::move(m)));
}

Result<AvReader::Kind> AvReader::next(VideoFrame& vf, Timestamp& video_ts, std::vector<float>& audio,
                                      std::int64_t& audio_first, Timestamp& audio_ts) {
  Impl& m = *impl_;
  auto when = [&] {
    const Timestamp t = std::max(m.last_video, m.audio_start == ts::kUnset ? ts::kUnset : m.audio_start + static_cast<Timestamp>(std::llround(static_cast<double>(m.audio_samples) * 1e6 / std::max(m.out_rate, 1))));
    return t == ts::kUnset ? std::string("the start") : fmt::format("t={:.3f} s", ts::to_seconds(t));
  };
  for (;;) {
    if (m.pending != nullptr) {
      const int err = avcodec_receive_frame(m.pending, m.frame);
      if (err == 0) {
        if (m.pending == m.vdec) {
          Timestamp t = m.now_us(m.frame->best_effort_timestamp, m.fmt->streams[m.vstream]->time_base);
          if (t == ts::kUnset || t <= m.last_video) t = m.last_video == ts::kUnset ? 0 : m.last_video + 1;
          m.last_video = t;
          Status s = m.convert_video(vf);
          av_frame_unref(m.frame);
          if (!s.is_ok()) return s;
          video_ts = t;
          return Kind::kVideo;
        }
        Status s = m.convert_audio(audio, audio_first, audio_ts);
        av_frame_unref(m.frame);
        if (!s.is_ok()) return s;
        if (audio.empty()) continue;
        return Kind::kAudio;
      }
      if (err == AVERROR(EAGAIN)) {
        m.pending = nullptr;
      } else if (err == AVERROR_EOF) {
        (m.pending == m.vdec ? m.vdone : m.adone) = true;
        m.pending = !m.vdone ? m.vdec : (!m.adone ? m.adec : nullptr);
        if (m.pending == nullptr) return Kind::kEnd;
      } else {
        AVCodecContext* bad = m.pending;
        m.pending = nullptr;
        return data_loss(fmt::format("{}: corrupt {} data near {}: {}", m.path, bad == m.vdec ? "video" : "audio",
                                     when(), av_error(err)));
      }
      continue;
    }
    if (m.eof) {
      m.pending = !m.vdone ? m.vdec : (!m.adone ? m.adec : nullptr);
      if (m.pending == nullptr) return Kind::kEnd;
      continue;
    }
    const int err = av_read_frame(m.fmt, m.pkt);
    if (err == AVERROR_EOF || (err < 0 && avio_feof(m.fmt->pb))) {
      m.eof = true;
      if (m.vdec) avcodec_send_packet(m.vdec, nullptr);
      if (m.adec) avcodec_send_packet(m.adec, nullptr);
      continue;
    }
    if (err < 0) return data_loss(fmt::format("{}: read error near {}: {}", m.path, when(), av_error(err)));
    AVCodecContext* dec = m.pkt->stream_index == m.vstream ? m.vdec : (m.pkt->stream_index == m.astream ? m.adec : nullptr);
    if (dec == nullptr) {
      av_packet_unref(m.pkt);
      continue;
    }
    const int serr = avcodec_send_packet(dec, m.pkt);
    av_packet_unref(m.pkt);
    m.pending = dec;
    if (serr < 0 && serr != AVERROR(EAGAIN)) {
      return data_loss(fmt::format("{}: corrupt {} packet near {}: {}", m.path, dec == m.vdec ? "video" : "audio",
                                   when(), av_error(serr)));
    }
  }
}

Result<DecodedAudio> decode_audio_track(const std::string& path, int rate) {
  AvOptions o;
  o.video = false;
  o.audio_rate = rate;
  o.audio_channels = 1;
  auto r = AvReader::open(path, o);
  if (!r) return r.status();
  DecodedAudio out;
  out.rate = rate > 0 ? rate : (*r)->info().audio_rate;
  VideoFrame frame;
  Timestamp vt = 0, at = 0;
  std::vector<float> chunk;
  std::int64_t first = 0;
  out.samples.reserve(static_cast<std::size_t>(std::max(0.0, (*r)->info().duration_s) * out.rate) + 1);
  for (;;) {
    auto k = (*r)->next(frame, vt, chunk, first, at);
    if (!k) return k.status();
    if (*k == AvReader::Kind::kEnd) break;
    if (*k != AvReader::Kind::kAudio) continue;
    if (out.samples.empty()) out.start_s = ts::to_seconds(at);  // the first chunk starts at sample 0
    out.samples.insert(out.samples.end(), chunk.begin(), chunk.end());
  }
  if (out.samples.empty()) return invalid_argument(path + ": no audio decoded");
  return out;
}

}  // namespace moodflow::media
