// AvReader: demuxes and decodes a media file with FFmpeg (libavformat/libavcodec), video frames to BGR
// (libswscale) and audio to float at a chosen rate and channel count (libswresample). Video and audio
// timestamps share one time base: µs from the container's start. Audio is stamped by sample count from
// the first audio frame's presentation time. Engine-free; one thread at a time; decoding reuses its
// buffers (no allocation per frame once sized).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "moodflow/packet.hpp"
#include "moodflow/status.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow::media {

struct AvInfo {
  bool has_video = false;
  bool has_audio = false;
  double duration_s = 0;  // container duration (0 when unknown)
  int width = 0, height = 0;
  double fps = 0;  // nominal (average) frame rate
  std::string video_codec, audio_codec;
  int audio_rate = 0, audio_channels = 0;
  double audio_tick_us = 0;  // one unit of the audio stream's time base
};

struct AvOptions {
  bool video = true;
  bool audio = true;
  int audio_rate = 0;      // 0: the file's rate
  int audio_channels = 1;  // 0: the file's channel count; 1: mix down to mono
  int width = 0, height = 0;  // 0: the file's size
  PixelFormat format = PixelFormat::kBgr8;
};

class AvReader {
 public:
  enum class Kind { kVideo, kAudio, kEnd };
  ~AvReader();
  AvReader(const AvReader&) = delete;
  AvReader& operator=(const AvReader&) = delete;

  // Errors name the file: missing, unreadable, no stream of a wanted kind, unsupported codec.
  static Result<std::unique_ptr<AvReader>> open(const std::string& path, const AvOptions& opt);
  const AvInfo& info() const noexcept;
  // Audio clock check: each decoded audio frame's presentation time minus the time its first sample has
  // by sample count. Drift is the least-squares slope of that offset over media time, in ms per hour
  // (0 when the samples match the timestamps); the max is the largest |offset| (µs).
  double audio_drift_ms_per_hour() const noexcept;
  double audio_clock_max_offset_us() const noexcept;
  // How far the offset wanders after the first audio frame (an encoder's priming frame may shift it
  // once): the measure of accumulated drift, in µs.
  double audio_clock_range_us() const noexcept;
  // After kEnd: a warning when the streams ended well before the container's duration (a file cut short whose
  // packets end cleanly, e.g. an MKV or MPEG-TS copied in part), naming the file and both times; else empty.
  std::string truncation_note() const;

  // Decodes until the next video frame or audio chunk. kVideo: `frame` and `video_ts` are set.
  // kAudio: `audio` holds the chunk's samples (interleaved), `audio_first_sample` its first sample
  // frame index in the stream, `audio_ts` = start + first_sample / rate. kEnd at the end of the file
  // (decoders flushed). A corrupt or truncated file is an error naming the file and media time.
  Result<Kind> next(VideoFrame& frame, Timestamp& video_ts, std::vector<float>& audio, std::int64_t& audio_first_sample,
                    Timestamp& audio_ts);

 private:
  struct Impl;
  explicit AvReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// The whole audio track of a media file (any container FFmpeg reads, or a plain WAV/FLAC), mixed to mono at `rate`
// Hz (0: the file's rate), and the time of its first sample in the container's time base (what video frames of the
// same file are stamped against). Errors name the file; a file without audio is one.
struct DecodedAudio {
  std::vector<float> samples;
  int rate = 0;
  double start_s = 0;
};
Result<DecodedAudio> decode_audio_track(const std::string& path, int rate = 0);

}  // namespace moodflow::media
