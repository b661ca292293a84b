// PortAudio devices (see pa_stream.hpp), and moodflow::io::list_audio_inputs() for `moodflow devices`.
// ALSA's messages are caught with a thread-local handler around each PortAudio call and JACK's through its
// error/info callbacks, so probing devices prints nothing. Reads and writes allocate nothing.
#include "io/model/pa_stream.hpp"

#include <dlfcn.h>
#include <portaudio.h>
#include <time.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <deque>
#include <mutex>
#include <utility>

// After <cstdarg> (it uses va_list), and in extern "C": alsa-lib 1.2.8 declares snd_lib_error_set_local
// after the header's own extern "C" block ends.
extern "C" {
#include <alsa/error.h>
}

#include <fmt/format.h>

#include "io/model/devices.hpp"

namespace moodflow::io {
namespace {

constexpr std::int64_t kStallNs = 2'000'000'000;  // no audio for this long: the device is gone
constexpr std::size_t kMaxLog = 64;

std::int64_t mono_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

void sleep_ns(std::int64_t ns) noexcept {
  if (ns <= 0) return;
  timespec t{static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
  while (nanosleep(&t, &t) != 0 && errno == EINTR) {
  }
}

// Pa_Initialize/Pa_Terminate and stream open/close (PortAudio is not thread-safe there).
std::mutex& pa_mutex() {
  static std::mutex m;
  return m;
}
int g_sessions = 0;

// What ALSA and JACK said during PortAudio calls.
std::mutex g_log_mu;
std::deque<std::string> g_log;
thread_local std::vector<std::string>* t_collect = nullptr;  // also collect here (for error messages)

void log_message(std::string m) {
  while (!m.empty() && (m.back() == '\n' || m.back() == ' ')) m.pop_back();
  if (m.empty()) return;
  if (t_collect != nullptr) t_collect->push_back(m);
  std::lock_guard lk(g_log_mu);
  g_log.push_back(std::move(m));
  if (g_log.size() > kMaxLog) g_log.pop_front();
}

void alsa_message(const char* file, int line, const char* func, int err, const char* fmt_text, va_list ap) {
  char text[512];
  std::vsnprintf(text, sizeof text, fmt_text, ap);
  std::string m = fmt::format("ALSA lib {}:{}:({}) {}", file != nullptr ? file : "?", line,
                              func != nullptr ? func : "?", text);
  if (err != 0) m += fmt::format(": {}", snd_strerror(err));
  log_message(std::move(m));
}

void jack_message(const char* text) { log_message(fmt::format("JACK: {}", text != nullptr ? text : "")); }

// ALSA's messages on this thread go to the log while it lives (snd_lib_error_set_local is per thread, so
// nothing else in the process is affected).
class QuietAlsa {
 public:
  explicit QuietAlsa(std::vector<std::string>* collect = nullptr)
      : prev_(snd_lib_error_set_local(&alsa_message)), prev_collect_(std::exchange(t_collect, collect)) {}
  ~QuietAlsa() {
    snd_lib_error_set_local(prev_);
    t_collect = prev_collect_;
  }
  QuietAlsa(const QuietAlsa&) = delete;
  QuietAlsa& operator=(const QuietAlsa&) = delete;

 private:
  snd_local_error_handler_t prev_;
  std::vector<std::string>* prev_collect_;
};

// PortAudio links libjack and its JACK host API tries to connect at Pa_Initialize; JACK prints "jack
// server is not running" through callbacks we can redirect, found at run time so that we need not link
// JACK ourselves (absent when PortAudio was built without it).
void quiet_jack() {
  using SetFn = void (*)(void (*)(const char*));
  for (const char* name : {"jack_set_error_function", "jack_set_info_function"}) {
    if (void* f = dlsym(RTLD_DEFAULT, name)) reinterpret_cast<SetFn>(f)(&jack_message);
  }
}

std::string lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}

bool has_direction(const AudioDeviceInfo& d, AudioDirection dir) {
  return dir == AudioDirection::kInput ? d.max_input_channels > 0 : d.max_output_channels > 0;
}
const char* direction_word(AudioDirection dir) { return dir == AudioDirection::kInput ? "input" : "output"; }

std::string strip_newline(std::string s) {
  while (!s.empty() && s.back() == '\n') s.pop_back();
  return s;
}

// " (ALSA: a | b)" from what ALSA said during a failed call (the last three messages), or "".
std::string alsa_said(const std::vector<std::string>& msgs) {
  if (msgs.empty()) return {};
  std::string r = " (";
  const std::size_t from = msgs.size() > 3 ? msgs.size() - 3 : 0;
  for (std::size_t i = from; i < msgs.size(); ++i) {
    if (i > from) r += " | ";
    r += msgs[i];
  }
  return r + ")";
}

std::string pa_error_text(long e) {
  std::string t = Pa_GetErrorText(static_cast<PaError>(e));
  if (e == paUnanticipatedHostError) {
    const PaHostErrorInfo* h = Pa_GetLastHostErrorInfo();
    if (h != nullptr && h->errorText != nullptr && h->errorText[0] != '\0') t += fmt::format(": {}", h->errorText);
  }
  return t;
}

std::string open_hint(long e, const AudioDeviceInfo& d) {
  if (e == paInvalidSampleRate) return fmt::format(" (the device's default rate is {:.0f} Hz)", d.default_sample_rate);
  if (e == paDeviceUnavailable) return " (is another program using it?)";
  if (e == paInvalidChannelCount) {
    return fmt::format(" (it has {} input and {} output channels)", d.max_input_channels, d.max_output_channels);
  }
  return {};
}

}  // namespace

// ---- session ----

PaSession::PaSession() {
  std::lock_guard lk(pa_mutex());
  if (g_sessions == 0) {
    quiet_jack();
    std::vector<std::string> said;
    QuietAlsa quiet(&said);
    const PaError e = Pa_Initialize();
    if (e != paNoError) {  // PortAudio: do not call Pa_Terminate after a failed Pa_Initialize
      error_ = fmt::format("PortAudio failed to initialise: {}{}", pa_error_text(e), alsa_said(said));
      return;
    }
  }
  ++g_sessions;
}

PaSession::~PaSession() {
  if (!ok()) return;
  std::lock_guard lk(pa_mutex());
  if (--g_sessions == 0) {
    QuietAlsa quiet;
    Pa_Terminate();
  }
}

int PaSession::live_sessions() noexcept {
  std::lock_guard lk(pa_mutex());
  return g_sessions;
}

std::vector<std::string> PaSession::probe_messages() {
  std::lock_guard lk(g_log_mu);
  return {g_log.begin(), g_log.end()};
}

std::vector<AudioDeviceInfo> PaSession::devices() const {
  std::vector<AudioDeviceInfo> out;
  if (!ok()) return out;
  const int n = Pa_GetDeviceCount();
  const PaDeviceIndex din = Pa_GetDefaultInputDevice();
  const PaDeviceIndex dout = Pa_GetDefaultOutputDevice();
  for (int i = 0; i < n; ++i) {
    const PaDeviceInfo* d = Pa_GetDeviceInfo(i);
    if (d == nullptr) continue;
    const PaHostApiInfo* h = Pa_GetHostApiInfo(d->hostApi);
    AudioDeviceInfo a;
    a.index = i;
    a.name = d->name != nullptr ? d->name : "";
    a.host_api = h != nullptr && h->name != nullptr ? h->name : "?";
    a.max_input_channels = d->maxInputChannels;
    a.max_output_channels = d->maxOutputChannels;
    a.default_sample_rate = d->defaultSampleRate;
    a.low_input_latency = d->defaultLowInputLatency;
    a.high_input_latency = d->defaultHighInputLatency;
    a.low_output_latency = d->defaultLowOutputLatency;
    a.high_output_latency = d->defaultHighOutputLatency;
    a.default_input = i == din;
    a.default_output = i == dout;
    out.push_back(std::move(a));
  }
  return out;
}

// ---- device lookup ----

std::string describe_devices(const std::vector<AudioDeviceInfo>& devices, AudioDirection dir) {
  std::string out;
  for (const auto& d : devices) {
    if (!has_direction(d, dir)) continue;
    const bool in = dir == AudioDirection::kInput;
    out += fmt::format("  [{}] {}: {}, {} {}, default {:.0f} Hz{}\n", d.index, d.name, d.host_api,
                       in ? d.max_input_channels : d.max_output_channels, in ? "in" : "out", d.default_sample_rate,
                       (in ? d.default_input : d.default_output) ? (in ? " (default input)" : " (default output)")
                                                                 : "");
  }
  if (out.empty()) {
    out = fmt::format("  (none: PortAudio sees no audio {} device: no sound card, or no ALSA {} PCM)\n",
                      direction_word(dir), dir == AudioDirection::kInput ? "capture" : "playback");
  }
  return out;
}

int find_device(const std::vector<AudioDeviceInfo>& devices, std::string_view spec, AudioDirection dir,
                std::string& error) {
  const char* what = direction_word(dir);
  auto fail = [&](const std::string& why) {
    error = strip_newline(fmt::format("{}; {} devices:\n{}", why, what, describe_devices(devices, dir)));
    return -1;
  };
  if (spec.empty()) {
    for (const auto& d : devices) {
      if (has_direction(d, dir) && (dir == AudioDirection::kInput ? d.default_input : d.default_output)) return d.index;
    }
    return fail(fmt::format("no default audio {} device", what));
  }
  if (std::all_of(spec.begin(), spec.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; }) &&
      spec.size() < 9) {
    const int idx = std::stoi(std::string(spec));
    for (const auto& d : devices) {
      if (d.index != idx) continue;
      if (!has_direction(d, dir)) return fail(fmt::format("audio device {} ('{}') has no {} channels", idx, d.name, what));
      return idx;
    }
    return fail(fmt::format("no audio device {}", idx));
  }
  const std::string want = lower(spec);
  std::vector<const AudioDeviceInfo*> partial;
  for (const auto& d : devices) {
    if (!has_direction(d, dir)) continue;
    const std::string name = lower(d.name);
    if (name == want) return d.index;
    if (name.find(want) != std::string::npos) partial.push_back(&d);
  }
  if (partial.size() == 1) return partial[0]->index;
  if (partial.empty()) return fail(fmt::format("no audio {} device matches '{}'", what, spec));
  std::string names;
  for (const auto* d : partial) names += fmt::format("{}'{}'", names.empty() ? "" : ", ", d->name);
  return fail(fmt::format("'{}' matches {} audio {} devices ({}): give the exact name or the index", spec,
                          partial.size(), what, names));
}

// ---- sample-count clock ----

namespace {
std::int64_t scaled(std::int64_t n, std::int64_t rate, std::int64_t unit) noexcept {
  // n / rate × unit without overflow for any stream length: whole seconds, then the remainder.
  return (n / rate) * unit + ((n % rate) * unit + rate / 2) / rate;
}
}  // namespace

std::int64_t sample_time_us(std::int64_t n, std::int64_t rate) noexcept { return scaled(n, rate, 1'000'000); }
std::int64_t sample_time_ns(std::int64_t n, std::int64_t rate) noexcept { return scaled(n, rate, 1'000'000'000); }

std::int64_t frames_lost_in_overflow(std::int64_t observed_ns, std::int64_t predicted_ns, std::int64_t rate,
                                     std::int64_t block_frames) noexcept {
  if (observed_ns <= predicted_ns) return 0;
  const auto lost = static_cast<std::int64_t>(
      std::llround(static_cast<double>(observed_ns - predicted_ns) * static_cast<double>(rate) / 1e9));
  return 2 * lost >= block_frames ? lost : 0;
}

// ---- device choice, shared by capture and playback ----

namespace {
// Checks the format, finds the device for `config.device` in direction `dir` and checks its channel
// count; returns its index (and fills `device`), or -1 with `error` set.
template <class Config>
int choose_device(PaSession& session, const Config& config, AudioDirection dir, AudioDeviceInfo& device,
                  std::string& error, bool* device_missing) {
  const bool in = dir == AudioDirection::kInput;
  if (device_missing != nullptr) *device_missing = false;
  if (config.sample_rate <= 0 || config.channels <= 0 || config.block_frames <= 0) {
    error = fmt::format("bad {} format: {} Hz, {} channel(s), {} frames per block", in ? "capture" : "playback",
                        config.sample_rate, config.channels, config.block_frames);
    return -1;
  }
  if (!session.ok()) {
    error = session.error();
    return -1;
  }
  const auto devices = session.devices();
  const int idx = find_device(devices, config.device, dir, error);
  if (idx < 0) {
    if (device_missing != nullptr) *device_missing = true;
    return -1;
  }
  device = *std::find_if(devices.begin(), devices.end(), [&](const auto& d) { return d.index == idx; });
  const int have = in ? device.max_input_channels : device.max_output_channels;
  if (config.channels > have) {
    error = fmt::format("audio {0} '{1}' has {2} {0} channel(s); {3} requested", in ? "input" : "output", device.name,
                        have, config.channels);
    return -1;
  }
  return idx;
}
}  // namespace

// ---- capture ----

std::unique_ptr<CaptureStream> CaptureStream::open(const CaptureConfig& config, std::string& error,
                                                   bool* device_missing) {
  std::unique_ptr<CaptureStream> s(new CaptureStream());
  const int idx = choose_device(s->session_, config, AudioDirection::kInput, s->device_, error, device_missing);
  if (idx < 0) return nullptr;
  s->config_ = config;
  const AudioDeviceInfo& d = s->device_;
  PaStreamParameters p{};
  p.device = idx;
  p.channelCount = config.channels;
  p.sampleFormat = paFloat32;
  p.suggestedLatency = config.low_latency ? d.low_input_latency : d.high_input_latency;
  p.hostApiSpecificStreamInfo = nullptr;
  PaStream* stream = nullptr;
  std::vector<std::string> said;
  PaError e;
  {
    std::lock_guard lk(pa_mutex());
    QuietAlsa quiet(&said);
    e = Pa_OpenStream(&stream, &p, nullptr, config.sample_rate, static_cast<unsigned long>(config.block_frames),
                      paClipOff, nullptr, nullptr);
  }
  if (e != paNoError) {
    error = fmt::format("cannot open audio input '{}' ({}) at {} Hz, {} channel(s), {} frames per block: {}{}{}",
                        d.name, d.host_api, config.sample_rate, config.channels, config.block_frames,
                        pa_error_text(e), open_hint(e, d), alsa_said(said));
    return nullptr;
  }
  s->stream_ = stream;
  const PaStreamInfo* info = Pa_GetStreamInfo(stream);
  if (info != nullptr && std::abs(info->sampleRate - config.sample_rate) > 0.5) {
    error = fmt::format("audio input '{}' runs at {:.2f} Hz, not the requested {} Hz", d.name, info->sampleRate,
                        config.sample_rate);
    return nullptr;  // the destructor closes the stream
  }
  s->latency_s_ = info != nullptr ? info->inputLatency : 0.0;
  s->staging_.assign(static_cast<std::size_t>(config.block_frames) * static_cast<std::size_t>(config.channels), 0.0f);
  return s;
}

CaptureStream::~CaptureStream() {
  if (stream_ == nullptr) return;
  std::lock_guard lk(pa_mutex());
  QuietAlsa quiet;
  if (started_) Pa_AbortStream(static_cast<PaStream*>(stream_));
  Pa_CloseStream(static_cast<PaStream*>(stream_));
}

std::string CaptureStream::describe_failure(const char* what, long pa_error) const {
  return fmt::format("{} audio input '{}' failed at stream time {:.3f} s: {}", what, device_.name,
                     static_cast<double>(sample_time_us(next_sample_, config_.sample_rate)) / 1e6,
                     pa_error_text(pa_error));
}

bool CaptureStream::start(std::string& error) {
  const PaError e = Pa_StartStream(static_cast<PaStream*>(stream_));
  if (e != paNoError) {
    error = describe_failure("starting", e);
    return false;
  }
  started_ = true;
  const double st = Pa_GetStreamTime(static_cast<PaStream*>(stream_));
  const std::int64_t now = mono_ns();
  stream_clock_monotonic_ = st > 0 && std::llabs(static_cast<std::int64_t>(st * 1e9) - now) < 100'000'000;
  last_data_ns_ = now;
  staged_ = 0;
  if (anchored_) resync_ = true;  // a restart: the gap is lost audio
  return true;
}

void CaptureStream::stop() noexcept {
  if (!started_) return;
  QuietAlsa quiet;
  Pa_AbortStream(static_cast<PaStream*>(stream_));
  started_ = false;
}

ReadStatus CaptureStream::read_block(float* out, CaptureBlock& block, std::string& error) {
  QuietAlsa quiet;
  if (!started_ && !start(error)) return ReadStatus::kError;
  auto* s = static_cast<PaStream*>(stream_);
  const std::int64_t frames = config_.block_frames;
  const std::int64_t ch = config_.channels;
  const std::int64_t rate = config_.sample_rate;
  const std::int64_t deadline = mono_ns() + sample_time_ns(frames, rate);
  while (staged_ < frames) {
    long avail = Pa_GetStreamReadAvailable(s);
    if (avail == paInputOverflowed) {  // an overrun PortAudio could not recover from at once
      ++pending_overflows_;
      resync_ = true;
      avail = 0;
    } else if (avail < 0) {
      error = describe_failure("reading", avail);
      return ReadStatus::kError;
    }
    if (avail > 0) {
      const long n = static_cast<long>(std::min<std::int64_t>(avail, frames - staged_));
      const PaError e = Pa_ReadStream(s, staging_.data() + staged_ * ch, static_cast<unsigned long>(n));
      if (e == paInputOverflowed) {
        ++pending_overflows_;
        resync_ = true;
      } else if (e != paNoError) {
        error = describe_failure("reading", e);
        return ReadStatus::kError;
      }
      staged_ += n;
      last_data_ns_ = mono_ns();
      continue;
    }
    const std::int64_t now = mono_ns();
    if (now - last_data_ns_ > kStallNs) {
      error = fmt::format("audio input '{}' delivered no audio for {:.1f} s at stream time {:.3f} s (unplugged, "
                          "or stopped by another program?)",
                          device_.name, static_cast<double>(now - last_data_ns_) / 1e9,
                          static_cast<double>(sample_time_us(next_sample_ + staged_, rate)) / 1e6);
      return ReadStatus::kError;
    }
    if (now >= deadline) break;
    // Frames come a period at a time; polling every <= 2 ms adds at most 2 ms of latency.
    const std::int64_t wait = std::clamp<std::int64_t>(sample_time_ns(frames - staged_, rate) / 8, 500'000, 2'000'000);
    sleep_ns(std::min(wait, deadline - now));
  }
  if (staged_ < frames) return ReadStatus::kNotYet;

  // The block's first frame was captured (frames read + frames still buffered) ago.
  long left = Pa_GetStreamReadAvailable(s);
  if (left < 0) left = 0;
  const std::int64_t observed = mono_ns() - sample_time_ns(frames + left, rate);
  if (!anchored_) {
    anchor_ns_ = observed;
    anchored_ = true;
  }
  std::int64_t predicted = anchor_ns_ + sample_time_ns(next_sample_, rate);
  if (resync_) {
    const std::int64_t skip = frames_lost_in_overflow(observed, predicted, rate, frames);
    next_sample_ += skip;
    frames_lost_ += skip;
    predicted = anchor_ns_ + sample_time_ns(next_sample_, rate);
    resync_ = false;
  }
  clock_offset_ns_ = observed - predicted;
  block.first_sample = next_sample_;
  block.capture_ns = predicted;
  block.overflows = pending_overflows_;
  overflows_ += pending_overflows_;
  pending_overflows_ = 0;
  std::memcpy(out, staging_.data(), static_cast<std::size_t>(frames * ch) * sizeof(float));
  staged_ = 0;
  next_sample_ += frames;
  return ReadStatus::kBlock;
}

// ---- playback ----

std::unique_ptr<PlaybackStream> PlaybackStream::open(const PlaybackConfig& config, std::string& error,
                                                     bool* device_missing) {
  std::unique_ptr<PlaybackStream> s(new PlaybackStream());
  const int idx = choose_device(s->session_, config, AudioDirection::kOutput, s->device_, error, device_missing);
  if (idx < 0) return nullptr;
  s->config_ = config;
  const AudioDeviceInfo& d = s->device_;
  PaStreamParameters p{};
  p.device = idx;
  p.channelCount = config.channels;
  p.sampleFormat = paFloat32;
  p.suggestedLatency = config.low_latency ? d.low_output_latency : d.high_output_latency;
  PaStream* stream = nullptr;
  std::vector<std::string> said;
  PaError e;
  {
    std::lock_guard lk(pa_mutex());
    QuietAlsa quiet(&said);
    e = Pa_OpenStream(&stream, nullptr, &p, config.sample_rate, static_cast<unsigned long>(config.block_frames),
                      paClipOff, nullptr, nullptr);
  }
  if (e != paNoError) {
    error = fmt::format("cannot open audio output '{}' ({}) at {} Hz, {} channel(s), {} frames per block: {}{}{}",
                        d.name, d.host_api, config.sample_rate, config.channels, config.block_frames,
                        pa_error_text(e), open_hint(e, d), alsa_said(said));
    return nullptr;
  }
  s->stream_ = stream;
  const PaStreamInfo* info = Pa_GetStreamInfo(stream);
  s->latency_s_ = info != nullptr ? info->outputLatency : 0.0;
  return s;
}

PlaybackStream::~PlaybackStream() {
  if (stream_ == nullptr) return;
  std::lock_guard lk(pa_mutex());
  QuietAlsa quiet;
  if (started_) Pa_AbortStream(static_cast<PaStream*>(stream_));
  Pa_CloseStream(static_cast<PaStream*>(stream_));
}

bool PlaybackStream::write(const float* samples, std::int64_t frames, bool drop_when_full, std::string& error) {
  QuietAlsa quiet;
  auto* s = static_cast<PaStream*>(stream_);
  auto fail = [&](const char* what, long e) {
    error = fmt::format("{} audio output '{}' failed after {:.3f} s of audio: {}", what, device_.name,
                        static_cast<double>(sample_time_us(written_, config_.sample_rate)) / 1e6, pa_error_text(e));
    return false;
  };
  if (!started_) {
    const PaError e = Pa_StartStream(s);
    if (e != paNoError) return fail("starting", e);
    started_ = true;
  }
  if (drop_when_full) {
    const long room = Pa_GetStreamWriteAvailable(s);
    if (room < 0 && room != paOutputUnderflowed) return fail("writing", room);
    if (room >= 0 && room < frames) {
      dropped_ += frames;
      return true;
    }
  }
  const PaError e = Pa_WriteStream(s, samples, static_cast<unsigned long>(frames));
  if (e == paOutputUnderflowed) {
    ++underflows_;
  } else if (e != paNoError) {
    return fail("writing", e);
  }
  written_ += frames;
  return true;
}

void PlaybackStream::drain() noexcept {
  if (!started_) return;
  // PortAudio's ALSA host drops what is queued on stop (it avoids snd_pcm_drain), so wait for it first.
  sleep_ns(static_cast<std::int64_t>(std::min(latency_s_, 0.5) * 1e9));
  QuietAlsa quiet;
  Pa_StopStream(static_cast<PaStream*>(stream_));
  started_ = false;
}

// ---- `moodflow devices` ----

std::string list_audio_inputs() {
  PaSession session;
  if (!session.ok()) return fmt::format("audio inputs: {}\n", session.error());
  const auto devices = session.devices();
  const PaVersionInfo* v = Pa_GetVersionInfo();
  const std::string version =
      v != nullptr ? fmt::format("{}.{}.{}", v->versionMajor, v->versionMinor, v->versionSubMinor) : "?";
  const bool any = std::any_of(devices.begin(), devices.end(), [](const auto& d) { return d.max_input_channels > 0; });
  if (!any) {
    return fmt::format("no audio input devices (PortAudio {} sees none: no sound card, or no ALSA capture PCM)\n",
                       version);
  }
  return fmt::format("audio inputs (PortAudio {}; use the name, a part of it, or the index as `device`):\n{}", version,
                     describe_devices(devices, AudioDirection::kInput));
}

}  // namespace moodflow::io
