// AudioTrack and mux(): the sound of a video file being written, and the finished file with it. The track takes
// blocks of samples at their time on the video's timeline and encodes them as they come (FFmpeg's own encoders: AAC
// for MP4, FLAC for Matroska, 16-bit PCM for AVI) into packets held in memory: a minute of mono takes about 0.5 MB
// as AAC, up to 6 MB as PCM at 48 kHz. mux() copies a video file's packets as they are (not re-encoded) into a new file
// beside the track's, with the track's sample 0 playing with the video's first frame. Engine-free; one thread at a
// time; allocates per encoded packet.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "moodflow/packet.hpp"
#include "moodflow/status.hpp"

namespace moodflow::media {

enum class AudioCodec { kAac, kFlac, kPcm16 };
// FFmpeg's name of the codec, which is what ffprobe shows: "aac", "flac", "pcm_s16le".
std::string_view to_string(AudioCodec c) noexcept;

class AudioTrack {
 public:
  // A block that starts within this much of the end of what is there follows it sample for sample: sources stamp
  // by sample count, rounded to µs, and a clock's jitter is not worth a click. Further off, a gap is filled with
  // silence and an overlap is cut, so a block never plays more than this far from its time.
  static constexpr Timestamp kJoinUs = 2000;

  ~AudioTrack();
  AudioTrack(const AudioTrack&) = delete;
  AudioTrack& operator=(const AudioTrack&) = delete;

  // Errors: this FFmpeg has no such encoder, or it refuses the rate or the channel count (AAC takes 7.35-96 kHz),
  // naming them.
  static Result<std::unique_ptr<AudioTrack>> open(AudioCodec codec, int sample_rate, int channels);
  AudioCodec codec() const noexcept;
  int sample_rate() const noexcept;
  int channels() const noexcept;

  // Places `frames` interleaved samples whose first plays at `at_us` (µs on the video's timeline: 0 is its first
  // frame). What falls before 0, or before the end of what is already placed, is cut; a gap is filled with silence.
  // Samples must be finite (the caller checks); they are clipped to [-1, 1]. Errors: the encoder failed.
  Status add(Timestamp at_us, const float* samples, std::int64_t frames);
  // Encodes what is placed before `until_us`. The rest waits in memory, so that finish() can end the track where
  // the video ends to the sample. Called with a block's time before the block is added, it lets the silence of a
  // long gap be encoded as it is filled in, not held.
  Status encode_until(Timestamp until_us);
  // Ends the track at `end_us` (silence up to it, anything placed after it dropped) and flushes the encoder. Once.
  Status finish(Timestamp end_us);

  // What placing did so far, in sample frames: silence filled in (gaps, a late start, up to the end), and samples
  // cut (before 0, overlaps, after the end).
  std::int64_t silence_frames() const noexcept;
  std::int64_t cut_frames() const noexcept;

 private:
  struct Impl;
  explicit AudioTrack(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
  friend Status mux(const std::string&, const std::string&, const AudioTrack*);
};

// Writes `out_path` (its container by its extension): the video stream of `video_path` copied packet for packet
// and, when `audio` is given (finished), its track, starting with the video's first frame. Errors name the file.
Status mux(const std::string& video_path, const std::string& out_path, const AudioTrack* audio);

}  // namespace moodflow::media
