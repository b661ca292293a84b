// PortAudio (ALSA) devices, engine-free: a refcounted session, device lookup, a capture stream stamped by
// sample count on CLOCK_MONOTONIC, a playback stream. open() allocates and may fail; read_block()/write()
// allocate nothing, one thread at a time per stream. PaSession is thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace moodflow::io {

enum class AudioDirection { kInput, kOutput };

struct AudioDeviceInfo {
  int index = -1;  // PortAudio's device index
  std::string name;
  std::string host_api;  // "ALSA", "JACK Audio Connection Kit", ...
  int max_input_channels = 0;
  int max_output_channels = 0;
  double default_sample_rate = 0;
  double low_input_latency = 0, high_input_latency = 0;    // seconds
  double low_output_latency = 0, high_output_latency = 0;  // seconds
  bool default_input = false, default_output = false;
};

// Pa_Initialize when the first session starts, Pa_Terminate when the last one ends. PortAudio (and ALSA
// under it) reads its configuration — ALSA_CONFIG_PATH, ~/.asoundrc — and lists its devices when the first
// session starts, so a change of configuration needs every session gone first. What ALSA and JACK print
// while PortAudio probes and opens devices ("ALSA lib ... Unknown PCM", "jack server is not running") goes
// to probe_messages() instead of stderr.
class PaSession {
 public:
  PaSession();
  ~PaSession();
  PaSession(const PaSession&) = delete;
  PaSession& operator=(const PaSession&) = delete;

  bool ok() const noexcept { return error_.empty(); }
  const std::string& error() const noexcept { return error_; }
  // Every device PortAudio sees, in index order. Allocates.
  std::vector<AudioDeviceInfo> devices() const;

  static int live_sessions() noexcept;
  // The last messages ALSA and JACK printed during PortAudio calls (oldest first, at most 64).
  static std::vector<std::string> probe_messages();

 private:
  std::string error_;
};

// Picks a device. "" is the default device of `dir`; a number is that device index; any other text is
// matched against the device names ignoring case, an exact name before a unique substring. Returns the
// device index, or -1 with `error` saying why and listing the devices of that direction.
int find_device(const std::vector<AudioDeviceInfo>& devices, std::string_view spec, AudioDirection dir,
                std::string& error);
// One line per device of `dir`: "  [1] default: ALSA, 128 in, default 44100 Hz (default input)".
std::string describe_devices(const std::vector<AudioDeviceInfo>& devices, AudioDirection dir);

// Stamping by sample count, in exact integer arithmetic (no drift however long the stream): the time of
// sample `n` at `rate` Hz from the stream start, rounded to the nearest µs / ns (halves up). n >= 0.
std::int64_t sample_time_us(std::int64_t n, std::int64_t rate) noexcept;
std::int64_t sample_time_ns(std::int64_t n, std::int64_t rate) noexcept;
// After an input overflow the device has dropped audio that no counter shows. When the observed
// monotonic time of a block's first sample is later than the sample count predicts by at least half a
// block, returns the frames to skip so that the stream's timestamps stay on the monotonic clock; else 0.
std::int64_t frames_lost_in_overflow(std::int64_t observed_ns, std::int64_t predicted_ns, std::int64_t rate,
                                     std::int64_t block_frames) noexcept;

struct CaptureConfig {
  std::string device;  // see find_device()
  int sample_rate = 16000;
  int channels = 1;
  int block_frames = 320;
  bool low_latency = true;  // the device's low or high suggested input latency
};

struct CaptureBlock {
  std::int64_t first_sample = 0;  // frame index in the stream (frames lost in overflows are skipped)
  std::int64_t capture_ns = 0;    // CLOCK_MONOTONIC time of the first frame: anchor + first_sample / rate
  std::uint32_t overflows = 0;    // input overflows PortAudio reported since the previous block
};

enum class ReadStatus { kBlock, kNotYet, kError };

// A blocking-API PortAudio input stream (paFloat32, interleaved), read one block at a time.
class CaptureStream {
 public:
  // Opens (does not start) the stream: device lookup, format and rate checks. nullptr and `error` on
  // failure; `device_missing` (when given) tells a device that is not there from one that would not open.
  static std::unique_ptr<CaptureStream> open(const CaptureConfig& config, std::string& error,
                                             bool* device_missing = nullptr);
  ~CaptureStream();
  CaptureStream(const CaptureStream&) = delete;
  CaptureStream& operator=(const CaptureStream&) = delete;

  // Copies the next block (block_frames × channels floats) to `out`. Starts the stream on the first call,
  // and anchors the monotonic clock there: the first block's first sample was captured when the read
  // returned less what was still buffered. Waits at most one block duration: kNotYet when the block is
  // not complete by then (the frames read so far are kept for the next call). kError, with `error`
  // naming the device and the stream time, when PortAudio fails or no audio arrived for 2 s. Allocates
  // nothing (`error` only on errors).
  ReadStatus read_block(float* out, CaptureBlock& block, std::string& error);
  // Stops capturing (Pa_AbortStream); read_block() restarts it. Safe to call twice.
  void stop() noexcept;

  const AudioDeviceInfo& device() const noexcept { return device_; }
  int sample_rate() const noexcept { return config_.sample_rate; }
  int channels() const noexcept { return config_.channels; }
  int block_frames() const noexcept { return config_.block_frames; }
  double input_latency_s() const noexcept { return latency_s_; }
  std::uint64_t overflows() const noexcept { return overflows_; }
  std::int64_t frames_lost() const noexcept { return frames_lost_; }
  std::int64_t next_sample() const noexcept { return next_sample_; }
  // Observed minus predicted capture time of the last block (ns): how far the device clock has moved
  // against the monotonic clock since the anchor (plus scheduling jitter; unpaced devices run ahead).
  std::int64_t clock_offset_ns() const noexcept { return clock_offset_ns_; }
  // Whether Pa_GetStreamTime() read CLOCK_MONOTONIC when the stream started (ALSA's devices and
  // PortAudio's own clock do on Linux). Informational: anchors are read from CLOCK_MONOTONIC directly.
  bool stream_clock_is_monotonic() const noexcept { return stream_clock_monotonic_; }

 private:
  CaptureStream() = default;
  bool start(std::string& error);
  std::string describe_failure(const char* what, long pa_error) const;

  PaSession session_;
  void* stream_ = nullptr;  // PaStream*
  CaptureConfig config_;
  AudioDeviceInfo device_;
  double latency_s_ = 0;
  bool started_ = false;
  bool stream_clock_monotonic_ = false;
  std::vector<float> staging_;  // the block being filled
  std::int64_t staged_ = 0;     // frames in staging_
  std::uint32_t pending_overflows_ = 0;
  bool anchored_ = false;
  bool resync_ = false;  // after an overflow or a restart: frames may have been lost
  std::uint64_t overflows_ = 0;
  std::int64_t frames_lost_ = 0;
  std::int64_t next_sample_ = 0;
  std::int64_t anchor_ns_ = 0;
  std::int64_t clock_offset_ns_ = 0;
  std::int64_t last_data_ns_ = 0;  // when frames last arrived (for the 2 s stall error)
};

struct PlaybackConfig {
  std::string device;  // see find_device()
  int sample_rate = 16000;
  int channels = 1;
  int block_frames = 320;
  bool low_latency = true;
};

// A blocking-API PortAudio output stream (paFloat32, interleaved).
class PlaybackStream {
 public:
  // As CaptureStream::open(); does not start the stream.
  static std::unique_ptr<PlaybackStream> open(const PlaybackConfig& config, std::string& error,
                                              bool* device_missing = nullptr);
  ~PlaybackStream();
  PlaybackStream(const PlaybackStream&) = delete;
  PlaybackStream& operator=(const PlaybackStream&) = delete;

  // Plays `frames` interleaved frames. With `drop_when_full`, a block that does not fit in the device's
  // buffer right now is dropped (counted) instead of waited for. Counts the underflows PortAudio reports
  // (silence it had to play because data came late). Starts the stream on the first call. false and
  // `error` when PortAudio fails. Allocates nothing.
  bool write(const float* samples, std::int64_t frames, bool drop_when_full, std::string& error);
  // Lets what is queued play out (up to the output latency, at most 0.5 s), then stops.
  void drain() noexcept;

  const AudioDeviceInfo& device() const noexcept { return device_; }
  double output_latency_s() const noexcept { return latency_s_; }
  std::uint64_t underflows() const noexcept { return underflows_; }
  std::int64_t frames_written() const noexcept { return written_; }
  std::int64_t frames_dropped() const noexcept { return dropped_; }

 private:
  PlaybackStream() = default;
  PaSession session_;
  void* stream_ = nullptr;  // PaStream*
  PlaybackConfig config_;
  AudioDeviceInfo device_;
  double latency_s_ = 0;
  bool started_ = false;
  std::uint64_t underflows_ = 0;
  std::int64_t written_ = 0;
  std::int64_t dropped_ = 0;
};

}  // namespace moodflow::io
