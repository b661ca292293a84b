// Audio files (WAV, FLAC, OGG, MP3, ... whatever libsndfile reads) as float samples, and streaming
// sample-rate conversion (libsamplerate). Engine-free; one thread at a time; read() and process()
// reuse caller buffers (no allocation once sized).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::media {

class AudioReader {
 public:
  ~AudioReader();
  AudioReader(const AudioReader&) = delete;
  AudioReader& operator=(const AudioReader&) = delete;
  // Errors name the file (missing, not an audio file, corrupt header).
  static Result<std::unique_ptr<AudioReader>> open(const std::string& path);
  int sample_rate() const noexcept { return rate_; }
  int channels() const noexcept { return channels_; }
  std::int64_t frames() const noexcept { return frames_; }  // sample frames in the file
  const std::string& format() const noexcept { return format_; }
  // A header that declares more audio than the file holds (a copy cut short, a download that stopped): a warning
  // naming the file and both sizes, else empty. The samples that are there are read as usual.
  const std::string& truncation_note() const noexcept { return truncation_; }
  // Reads up to `n` frames (interleaved) into `out`; returns the frames read (0 at the end).
  Result<std::int64_t> read(float* out, std::int64_t n);
  Status seek(std::int64_t frame);

 private:
  AudioReader() = default;
  void* file_ = nullptr;  // SNDFILE*
  std::string path_, format_, truncation_;
  int rate_ = 0, channels_ = 0;
  std::int64_t frames_ = 0, pos_ = 0;
};

// Mixes interleaved `channels`-channel audio down to mono (the mean of the channels), in place.
void mix_to_mono(std::vector<float>& samples, int channels);

class Resampler {
 public:
  ~Resampler();
  Resampler(const Resampler&) = delete;
  Resampler& operator=(const Resampler&) = delete;
  // quality: 0 best (SRC_SINC_BEST_QUALITY) .. 2 fastest sinc; 3 zero-order hold, 4 linear.
  static Result<std::unique_ptr<Resampler>> create(int in_rate, int out_rate, int channels, int quality = 1);
  // Converts `frames` input frames, appending the output to `out`. `end`: no more input (flushes).
  Status process(const float* in, std::int64_t frames, bool end, std::vector<float>& out);
  double ratio() const noexcept { return ratio_; }

 private:
  Resampler() = default;
  void* state_ = nullptr;  // SRC_STATE*
  int channels_ = 1;
  double ratio_ = 1.0;
  std::vector<float> scratch_;
};

// WAV writer (libsndfile): 16-bit PCM or 32-bit float. The header is valid after every flush()/close().
class WavWriter {
 public:
  ~WavWriter();
  WavWriter(const WavWriter&) = delete;
  WavWriter& operator=(const WavWriter&) = delete;
  static Result<std::unique_ptr<WavWriter>> open(const std::string& path, int rate, int channels, bool float32);
  Status write(const float* samples, std::int64_t frames);
  // Rewrites the header for what has been written so far.
  Status flush();
  Status close();
  std::int64_t frames_written() const noexcept { return written_; }

 private:
  WavWriter() = default;
  void* file_ = nullptr;
  std::string path_;
  int channels_ = 1;
  std::int64_t written_ = 0;
};

}  // namespace moodflow::media
