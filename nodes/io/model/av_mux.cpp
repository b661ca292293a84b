// AudioTrack and mux() (see av_mux.hpp): FFmpeg encode (libavcodec) and stream copy (libavformat).
#include "av_mux.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <vector>

#include "av_error.hpp"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/channel_layout.h>
}

namespace moodflow::media {
namespace {

// The sample formats the converter below writes, in the order it prefers them (the encoder's own order decides
// among them): AAC takes planar float, FLAC and PCM 16-bit integers.
bool convertible(AVSampleFormat f) {
  return f == AV_SAMPLE_FMT_FLTP || f == AV_SAMPLE_FMT_FLT || f == AV_SAMPLE_FMT_S16 || f == AV_SAMPLE_FMT_S16P;
}

void convert(const float* in, int frames, int channels, AVFrame* out) {
  const auto fmt = static_cast<AVSampleFormat>(out->format);
  const bool planar = av_sample_fmt_is_planar(fmt) != 0;
  for (int i = 0; i < frames; ++i) {
    for (int c = 0; c < channels; ++c) {
      const float v = std::clamp(in[static_cast<std::size_t>(i) * static_cast<std::size_t>(channels) + static_cast<std::size_t>(c)], -1.0f, 1.0f);
      const int at = planar ? i : i * channels + c;
      std::uint8_t* plane = out->extended_data[planar ? c : 0];
      if (fmt == AV_SAMPLE_FMT_FLTP || fmt == AV_SAMPLE_FMT_FLT) {
        reinterpret_cast<float*>(plane)[at] = v;
      } else {
        reinterpret_cast<std::int16_t*>(plane)[at] = static_cast<std::int16_t>(std::lrintf(v * 32767.0f));
      }
    }
  }
}
}  // namespace

std::string_view to_string(AudioCodec c) noexcept {
  switch (c) {
    case AudioCodec::kAac: return "aac";
    case AudioCodec::kFlac: return "flac";
    case AudioCodec::kPcm16: return "pcm_s16le";
  }
  return "?";
}

struct AudioTrack::Impl {
  AudioCodec codec = AudioCodec::kAac;
  int rate = 0, channels = 0, frame_size = 0;
  AVCodecContext* enc = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* pkt = nullptr;
  std::vector<AVPacket*> packets;  // encoded, in order
  // Placed samples not yet encoded (interleaved); raw[0] is sample frame `raw_start` of the track.
  std::vector<float> raw;
  std::int64_t raw_start = 0;
  std::int64_t limit = 0;  // samples before this may be encoded (encode_until)
  std::int64_t drop_from = INT64_MAX;  // packets from here on are after the end (finish)
  std::int64_t silence = 0, cut = 0;
  bool finished = false;

  ~Impl() {
    for (AVPacket*& p : packets) av_packet_free(&p);
    av_packet_free(&pkt);
    av_frame_free(&frame);
    avcodec_free_context(&enc);
  }

  std::int64_t placed_end() const { return raw_start + static_cast<std::int64_t>(raw.size()) / channels; }
  std::int64_t samples_at(Timestamp us) const { return std::llround(static_cast<double>(us) * rate / 1e6); }

  Status receive() {
    for (;;) {
      const int err = avcodec_receive_packet(enc, pkt);
      if (err == AVERROR(EAGAIN) || err == AVERROR_EOF) return Status::ok();
      if (err < 0) return internal_error(fmt::format("the {} encoder failed: {}", to_string(codec), av_error(err)));
      AVPacket* keep = av_packet_alloc();
      if (keep == nullptr) return internal_error("out of memory");
      av_packet_move_ref(keep, pkt);
      packets.push_back(keep);
    }
  }

  // Encodes the first `n` raw sample frames as one encoder frame.
  Status encode(int n) {
    int err = av_frame_make_writable(frame);
    if (err < 0) return internal_error(fmt::format("the {} encoder's frame: {}", to_string(codec), av_error(err)));
    frame->nb_samples = n;
    frame->pts = raw_start;
    convert(raw.data(), n, channels, frame);
    err = avcodec_send_frame(enc, frame);
    if (err < 0) return internal_error(fmt::format("the {} encoder failed: {}", to_string(codec), av_error(err)));
    raw.erase(raw.begin(), raw.begin() + static_cast<std::ptrdiff_t>(n) * channels);
    raw_start += n;
    return receive();
  }

  // Encodes every whole encoder frame that lies before `limit`.
  Status encode_ready() {
    while (raw_start + frame_size <= limit && placed_end() - raw_start >= frame_size) {
      if (Status s = encode(frame_size); !s.is_ok()) return s;
    }
    return Status::ok();
  }

  // Silence a frame at a time, encoded as it goes: a long gap costs no memory.
  Status fill_silence(std::int64_t n) {
    silence += n;
    while (n > 0) {
      const std::int64_t k = std::min<std::int64_t>(n, frame_size);
      raw.insert(raw.end(), static_cast<std::size_t>(k) * static_cast<std::size_t>(channels), 0.0f);
      n -= k;
      if (Status s = encode_ready(); !s.is_ok()) return s;
    }
    return Status::ok();
  }
};

AudioTrack::AudioTrack(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
AudioTrack::~AudioTrack() = default;

Result<std::unique_ptr<AudioTrack>> AudioTrack::open(AudioCodec codec, int sample_rate, int channels) {
  av_log_set_level(AV_LOG_QUIET);  // problems come back as Status values
  if (sample_rate <= 0 || channels <= 0 || channels > 8) {
    return invalid_argument(fmt::format("audio of {} Hz x{}: a sound track takes 1-8 channels at a positive rate", sample_rate, channels));
  }
  const AVCodec* c = avcodec_find_encoder_by_name(std::string(to_string(codec)).c_str());
  if (c == nullptr) return not_found(fmt::format("this FFmpeg has no {} encoder", to_string(codec)));
  auto m = std::make_unique<Impl>();
  m->codec = codec;
  m->rate = sample_rate;
  m->channels = channels;
  m->enc = avcodec_alloc_context3(c);
  m->frame = av_frame_alloc();
  m->pkt = av_packet_alloc();
  if (m->enc == nullptr || m->frame == nullptr || m->pkt == nullptr) return internal_error("out of memory");
  AVCodecContext* e = m->enc;
  e->sample_rate = sample_rate;
  av_channel_layout_default(&e->ch_layout, channels);
  e->time_base = AVRational{1, sample_rate};
  e->sample_fmt = AV_SAMPLE_FMT_NONE;
  for (const AVSampleFormat* f = c->sample_fmts; f != nullptr && *f != AV_SAMPLE_FMT_NONE; ++f) {
    if (convertible(*f)) {
      e->sample_fmt = *f;
      break;
    }
  }
  if (e->sample_fmt == AV_SAMPLE_FMT_NONE) return internal_error(fmt::format("the {} encoder takes no sample format this writer converts to", to_string(codec)));
  e->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;  // MP4 and Matroska keep the codec's configuration in the header
  e->thread_count = 1;                      // one core per node: the graph parallelises across nodes
  if (codec == AudioCodec::kAac) e->bit_rate = 64000 * channels;  // speech: transparent enough for a preview
  if (int err = avcodec_open2(e, c, nullptr); err < 0) {
    std::string rates;
    for (const int* r = c->supported_samplerates; r != nullptr && *r != 0; ++r) rates += fmt::format("{}{}", rates.empty() ? "" : ", ", *r);
    return invalid_argument(fmt::format("the {} encoder does not take {} Hz x{}: {}{}", to_string(codec), sample_rate, channels, av_error(err),
                                        rates.empty() ? "" : fmt::format(" (its rates: {} Hz)", rates)));
  }
  // PCM takes frames of any size; 1024 keeps the packets as small as AAC's.
  m->frame_size = e->frame_size > 0 ? e->frame_size : 1024;
  m->frame->format = e->sample_fmt;
  m->frame->sample_rate = sample_rate;
  m->frame->nb_samples = m->frame_size;
  if (av_channel_layout_copy(&m->frame->ch_layout, &e->ch_layout) < 0 || av_frame_get_buffer(m->frame, 0) < 0) {
    return internal_error("out of memory");
  }
  return std::unique_ptr<AudioTrack>(new AudioTrack(std::move(m)));
}

AudioCodec AudioTrack::codec() const noexcept { return impl_->codec; }
int AudioTrack::sample_rate() const noexcept { return impl_->rate; }
int AudioTrack::channels() const noexcept { return impl_->channels; }
std::int64_t AudioTrack::silence_frames() const noexcept { return impl_->silence; }
std::int64_t AudioTrack::cut_frames() const noexcept { return impl_->cut; }

Status AudioTrack::add(Timestamp at_us, const float* samples, std::int64_t frames) {
  Impl& m = *impl_;
  if (m.finished) return internal_error("audio added to a finished track");
  const std::int64_t end = m.placed_end();
  std::int64_t pos = m.samples_at(at_us);
  if (std::llabs(pos - end) <= m.samples_at(kJoinUs)) pos = end;
  if (pos > end) {
    if (Status s = m.fill_silence(pos - end); !s.is_ok()) return s;
  }
  const std::int64_t skip = std::clamp<std::int64_t>(end - pos, 0, frames);
  m.cut += skip;
  const auto ch = static_cast<std::size_t>(m.channels);
  m.raw.insert(m.raw.end(), samples + static_cast<std::size_t>(skip) * ch, samples + static_cast<std::size_t>(frames) * ch);
  return m.encode_ready();
}

Status AudioTrack::encode_until(Timestamp until_us) {
  Impl& m = *impl_;
  if (m.finished) return Status::ok();
  m.limit = std::max(m.limit, m.samples_at(until_us));
  return m.encode_ready();
}

Status AudioTrack::finish(Timestamp end_us) {
  Impl& m = *impl_;
  if (m.finished) return Status::ok();
  const std::int64_t end = std::max<std::int64_t>(m.samples_at(end_us), 0);
  m.limit = std::max(m.limit, end);
  if (m.placed_end() < end) {
    if (Status s = m.fill_silence(end - m.placed_end()); !s.is_ok()) return s;
  } else if (m.placed_end() > end) {
    const std::int64_t keep = std::max<std::int64_t>(end - m.raw_start, 0);
    m.cut += m.placed_end() - m.raw_start - keep;
    m.raw.resize(static_cast<std::size_t>(keep) * static_cast<std::size_t>(m.channels));
    // Encoded past the end already (the video's timeline ran slower than the sound's): whole packets are dropped.
    if (m.raw_start > end) m.drop_from = end;
  }
  while (m.placed_end() > m.raw_start) {
    const int n = static_cast<int>(std::min<std::int64_t>(m.placed_end() - m.raw_start, m.frame_size));
    if (Status s = m.encode(n); !s.is_ok()) return s;  // the encoders take a short last frame
  }
  m.finished = true;
  if (int err = avcodec_send_frame(m.enc, nullptr); err < 0) {
    return internal_error(fmt::format("the {} encoder failed to flush: {}", to_string(m.codec), av_error(err)));
  }
  return m.receive();
}

namespace {
// Closes both files whatever happens (an error midway leaves no open handle).
struct MuxFiles {
  AVFormatContext* in = nullptr;
  AVFormatContext* out = nullptr;
  AVPacket* video = nullptr;  // the next video packet, read ahead to interleave
  AVPacket* audio = nullptr;
  ~MuxFiles() {
    av_packet_free(&video);
    av_packet_free(&audio);
    if (in != nullptr) avformat_close_input(&in);
    if (out != nullptr) {
      if (out->pb != nullptr && (out->oformat->flags & AVFMT_NOFILE) == 0) avio_closep(&out->pb);
      avformat_free_context(out);
    }
  }
};
}  // namespace

Status mux(const std::string& video_path, const std::string& out_path, const AudioTrack* audio) {
  av_log_set_level(AV_LOG_QUIET);
  if (audio != nullptr && !audio->impl_->finished) return internal_error("mux() before the audio track's finish()");
  MuxFiles f;
  int err = avformat_open_input(&f.in, video_path.c_str(), nullptr, nullptr);
  if (err < 0) return io_error(fmt::format("{}: cannot open the video to mux: {}", video_path, av_error(err)));
  if ((err = avformat_find_stream_info(f.in, nullptr)) < 0) return data_loss(fmt::format("{}: unreadable: {}", video_path, av_error(err)));
  const int vs = av_find_best_stream(f.in, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (vs < 0) return data_loss(fmt::format("{}: no video stream", video_path));
  const AVStream* iv = f.in->streams[vs];
  if ((err = avformat_alloc_output_context2(&f.out, nullptr, nullptr, out_path.c_str())) < 0) {
    return invalid_argument(fmt::format("{}: no container for this file name: {}", out_path, av_error(err)));
  }
  AVStream* ov = avformat_new_stream(f.out, nullptr);
  if (ov == nullptr || avcodec_parameters_copy(ov->codecpar, iv->codecpar) < 0) return internal_error("out of memory");
  ov->codecpar->codec_tag = 0;  // the output container picks its own tag for the codec
  ov->time_base = iv->time_base;
  ov->avg_frame_rate = iv->avg_frame_rate;
  ov->r_frame_rate = iv->r_frame_rate;
  AVStream* oa = nullptr;
  const AudioTrack::Impl* a = audio != nullptr ? audio->impl_.get() : nullptr;
  if (a != nullptr) {
    if (avformat_query_codec(f.out->oformat, a->enc->codec_id, FF_COMPLIANCE_NORMAL) == 0) {  // < 0: the muxer cannot tell
      return invalid_argument(fmt::format("{}: a {} file cannot hold {} audio", out_path, f.out->oformat->name, to_string(a->codec)));
    }
    oa = avformat_new_stream(f.out, nullptr);
    if (oa == nullptr || avcodec_parameters_from_context(oa->codecpar, a->enc) < 0) return internal_error("out of memory");
    oa->time_base = a->enc->time_base;
  }
  if ((f.out->oformat->flags & AVFMT_NOFILE) == 0 && (err = avio_open(&f.out->pb, out_path.c_str(), AVIO_FLAG_WRITE)) < 0) {
    return io_error(fmt::format("{}: cannot write: {}", out_path, av_error(err)));
  }
  if ((err = avformat_write_header(f.out, nullptr)) < 0) return io_error(fmt::format("{}: cannot write the header: {}", out_path, av_error(err)));

  // The audio's sample 0 plays with the video's first frame, wherever the video file put that.
  const AVRational atb = a != nullptr ? a->enc->time_base : AVRational{1, 1};
  const std::int64_t offset = iv->start_time == AV_NOPTS_VALUE ? 0 : av_rescale_q(iv->start_time, iv->time_base, atb);
  f.video = av_packet_alloc();
  f.audio = av_packet_alloc();
  if (f.video == nullptr || f.audio == nullptr) return internal_error("out of memory");
  std::size_t next_audio = 0;
  const std::size_t n_audio = a != nullptr ? a->packets.size() : 0;
  bool have_video = false, video_done = false;
  for (;;) {
    while (!have_video && !video_done) {
      err = av_read_frame(f.in, f.video);
      if (err == AVERROR_EOF) {
        video_done = true;
      } else if (err < 0) {
        return data_loss(fmt::format("{}: reading the video to mux: {}", video_path, av_error(err)));
      } else if (f.video->stream_index == vs) {
        have_video = true;
      } else {
        av_packet_unref(f.video);
      }
    }
    while (next_audio < n_audio && a->packets[next_audio]->pts != AV_NOPTS_VALUE && a->packets[next_audio]->pts >= a->drop_from) ++next_audio;
    if (!have_video && next_audio >= n_audio) break;
    // Interleaved by decoding time, as the muxer wants them.
    const AVPacket* ap = next_audio < n_audio ? a->packets[next_audio] : nullptr;
    const bool video_first = have_video && (ap == nullptr || f.video->dts == AV_NOPTS_VALUE ||
                                            av_compare_ts(f.video->dts, iv->time_base, ap->dts + offset, atb) <= 0);
    AVPacket* out = video_first ? f.video : f.audio;
    if (video_first) {
      av_packet_rescale_ts(out, iv->time_base, ov->time_base);
      out->stream_index = ov->index;
      out->pos = -1;
      have_video = false;
    } else {
      if ((err = av_packet_ref(out, ap)) < 0) return internal_error("out of memory");
      if (out->pts != AV_NOPTS_VALUE) out->pts += offset;
      if (out->dts != AV_NOPTS_VALUE) out->dts += offset;
      av_packet_rescale_ts(out, atb, oa->time_base);
      out->stream_index = oa->index;
      ++next_audio;
    }
    // The muxer takes the packet's data and leaves it blank.
    if ((err = av_interleaved_write_frame(f.out, out)) < 0) return io_error(fmt::format("{}: write failed: {}", out_path, av_error(err)));
  }
  if ((err = av_write_trailer(f.out)) < 0) return io_error(fmt::format("{}: write failed: {}", out_path, av_error(err)));
  if ((f.out->oformat->flags & AVFMT_NOFILE) == 0 && (err = avio_closep(&f.out->pb)) < 0) {
    return io_error(fmt::format("{}: write failed: {}", out_path, av_error(err)));
  }
  return Status::ok();
}

}  // namespace moodflow::media
