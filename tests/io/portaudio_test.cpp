// portaudio_input / portaudio_output on the real PortAudio → ALSA path: ALSA's `file` plugin fakes a mic
// (samples from a raw file of real speech) and a speaker (writes a file); plus the pure parts (sample-count
// stamping, device lookup). Every test that opens PortAudio starts a fresh session.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#include "common/data.hpp"
#include "io/model/devices.hpp"
#include "io/model/pa_stream.hpp"
#include "moodflow/clock.hpp"
#include "moodflow/graph.hpp"
#include "moodflow/runtime.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {
namespace {

namespace fs = std::filesystem;

constexpr const char* kSystemAlsaConf = "/usr/share/alsa/alsa.conf";

// ---- real speech ----

std::vector<std::int16_t> read_raw_s16(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::vector<std::int16_t> s(bytes.size() / 2);
  std::memcpy(s.data(), bytes.data(), s.size() * 2);  // little-endian host (x86-64, arm64)
  return s;
}

// The samples of a 16-bit PCM WAV (first channel of the `data` chunk), or nullopt when it is not one.
std::optional<std::vector<std::int16_t>> read_wav_s16(const fs::path& p, int& rate, int& channels) {
  std::ifstream f(p, std::ios::binary);
  std::vector<unsigned char> b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  auto u32 = [&](std::size_t o) { return b[o] | b[o + 1] << 8 | b[o + 2] << 16 | static_cast<std::uint32_t>(b[o + 3]) << 24; };
  auto u16 = [&](std::size_t o) { return static_cast<std::uint16_t>(b[o] | b[o + 1] << 8); };
  if (b.size() < 12 || std::memcmp(b.data(), "RIFF", 4) != 0 || std::memcmp(b.data() + 8, "WAVE", 4) != 0) return {};
  int bits = 0;
  for (std::size_t o = 12; o + 8 <= b.size();) {
    const std::uint32_t len = u32(o + 4);
    if (std::memcmp(b.data() + o, "fmt ", 4) == 0) {
      channels = u16(o + 10);
      rate = static_cast<int>(u32(o + 12));
      bits = u16(o + 22);
    } else if (std::memcmp(b.data() + o, "data", 4) == 0 && bits == 16 && channels >= 1) {
      const std::size_t n = std::min<std::size_t>(len, b.size() - o - 8) / 2 / static_cast<std::size_t>(channels);
      std::vector<std::int16_t> s(n);
      for (std::size_t i = 0; i < n; ++i) s[i] = static_cast<std::int16_t>(u16(o + 8 + i * 2 * static_cast<std::size_t>(channels)));
      return s;
    }
    o += 8 + len + (len & 1);
  }
  return {};
}

std::vector<float> to_float(const std::vector<std::int16_t>& s) {
  std::vector<float> f(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) f[i] = static_cast<float>(s[i]) / 32768.0f;
  return f;
}

// ---- the fake microphone ----

// A temporary ALSA configuration (ALSA_CONFIG_PATH), in force for the PortAudio sessions started while it
// lives:
//   moodflow_mic      capture: the `file` plugin over `null`, its samples read from `infile`
//   moodflow_speaker  playback: the `file` plugin over `null`, what it plays written to `speaker.f32`
//   default           plug → capture moodflow_mic / playback moodflow_speaker
// It is self-contained unless `with_system_conf`: the system alsa.conf loads /etc/alsa/conf.d and
// ~/.asoundrc after our definitions, and on a desktop those set `pcm.!default` to PulseAudio/PipeWire, so
// `default` would be the user's real microphone. (null, file, plug and asym are built into alsa-lib.)
// The infile is float32: the `file` plugin reads it raw in whatever format the PCM is opened with, and
// PortAudio opens paFloat32, so plug passes the samples through untouched. (A 16-bit infile needs plug to
// convert to float above the file plugin, and there alsa-lib 1.2.8 loses one period in three: plug's
// converter asks the file plugin for every contiguous frame (mmap_begin, which reads them from the
// infile) but commits only what fits its own buffer. A real card has no such layer in between.)
// The `null` slave paces nothing: reads return as fast as the file can be read. Past the end of the
// infile the device keeps serving its last buffer.
class FakeAlsa {
 public:
  explicit FakeAlsa(const std::vector<float>& mic, const std::string& plug_slave_extra = "",
                    bool with_system_conf = false) {
    static int n = 0;
    dir_ = fs::temp_directory_path() / ("moodflow_pa_" + std::to_string(getpid()) + "_" + std::to_string(n++));
    fs::create_directories(dir_);
    {
      std::ofstream f(dir_ / "mic.f32", std::ios::binary);
      f.write(reinterpret_cast<const char*>(mic.data()), static_cast<std::streamsize>(mic.size() * sizeof(float)));
    }
    const std::string conf = (with_system_conf ? "<" + std::string(kSystemAlsaConf) + ">\n" : std::string()) +
                             "pcm.moodflow_mic { type file slave.pcm { type null } file \"/dev/null\" infile \"" +
                             (dir_ / "mic.f32").string() + "\" format \"raw\" }\n" +
                             "pcm.moodflow_speaker { type file slave.pcm { type null } file \"" +
                             (dir_ / "speaker.f32").string() + "\" format \"raw\" }\n" +
                             "pcm.!default { type plug slave { pcm { type asym capture.pcm \"moodflow_mic\" "
                             "playback.pcm \"moodflow_speaker\" } " +
                             plug_slave_extra + " } }\n";
    std::ofstream(dir_ / "asound.conf") << conf;
    if (const char* old = std::getenv("ALSA_CONFIG_PATH")) old_ = old;
    setenv("ALSA_CONFIG_PATH", (dir_ / "asound.conf").c_str(), 1);
  }
  ~FakeAlsa() {
    if (old_) {
      setenv("ALSA_CONFIG_PATH", old_->c_str(), 1);
    } else {
      unsetenv("ALSA_CONFIG_PATH");
    }
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path speaker() const { return dir_ / "speaker.f32"; }

 private:
  fs::path dir_;
  std::optional<std::string> old_;
};

// PortAudio reads the ALSA configuration when its first session starts.
#define REQUIRE_FRESH_PORTAUDIO() \
  ASSERT_EQ(io::PaSession::live_sessions(), 0) << "a PortAudio session outlived its test"

struct Capture {
  std::vector<float> samples;  // every block, concatenated
  std::vector<Packet> packets;
  Status status;
};

// Runs portaudio_input with `params` through the harness until `want` samples came (or an error).
Capture capture(const std::string& params, std::size_t want) {
  Capture c;
  auto h = testing::NodeHarness::create("portaudio_input", params, RunMode::kLive);
  if (!h) {
    c.status = h.status();
    return c;
  }
  auto& n = **h;
  c.status = n.open();
  if (!c.status) return c;
  for (int calls = 0; c.samples.size() < want && calls < 100000; ++calls) {
    c.status = n.run();
    if (!c.status) break;
    auto& out = n.output("audio");
    for (auto& p : out) {
      const auto& b = p.get<AudioBlock>();
      c.samples.insert(c.samples.end(), b.samples.begin(), b.samples.end());
      c.packets.push_back(std::move(p));
    }
    out.clear();
  }
  Status closed = n.close();
  if (c.status) c.status = closed;
  return c;
}

// Where `expected` starts in `got` (ALSA may put silence first), searched over the first `range` samples.
long alignment(const std::vector<float>& got, const std::vector<float>& expected, long range = 8000) {
  const std::size_t probe = 256;
  for (long off = 0; off < range && static_cast<std::size_t>(off) + probe <= got.size(); ++off) {
    if (std::equal(expected.begin(), expected.begin() + probe, got.begin() + off)) return off;
  }
  return -1;
}

// The capture of real speech, checked sample by sample, with timestamps and capture times.
void expect_faithful_capture(const std::vector<std::int16_t>& speech) {
  const std::vector<float> expected = to_float(speech);
  FakeAlsa fake(expected);
  const std::int64_t before = monotonic_now_ns();
  ::testing::internal::CaptureStderr();
  Capture c = capture("sample_rate = 16000.0\nblock_frames = 320", expected.size());
  const std::string said = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(c.status) << c.status.to_string();
  ASSERT_GE(c.samples.size(), expected.size());

  // The samples: the file's, exactly (s16 → float is exact in float; allow one float ulp anyway).
  const long off = alignment(c.samples, expected);
  ASSERT_GE(off, 0) << "the speech does not appear in the first 8000 captured samples";
  EXPECT_EQ(off, 0) << "ALSA put " << off << " samples of silence before the file";
  ::testing::Test::RecordProperty("leading_silence_samples", static_cast<int>(off));
  std::size_t mismatches = 0, first_bad = 0;
  for (std::size_t i = 0; i + static_cast<std::size_t>(off) < c.samples.size() && i < expected.size(); ++i) {
    if (std::fabs(c.samples[i + static_cast<std::size_t>(off)] - expected[i]) > 1.0f / 65536.0f) {
      if (mismatches++ == 0) first_bad = i;
    }
  }
  EXPECT_EQ(mismatches, 0u) << "first mismatch at sample " << first_bad;

  // Stamped by sample count: block k holds samples 320k.., at round(320k · 1e6 / 16000) µs; the capture
  // time is one monotonic anchor + sample count, so it steps by exactly the block duration (20 ms).
  ASSERT_EQ(c.packets.size(), (expected.size() + 319) / 320);
  for (std::size_t k = 0; k < c.packets.size(); ++k) {
    const Packet& p = c.packets[k];
    const auto& b = p.get<AudioBlock>();
    const auto first = static_cast<std::int64_t>(k) * 320;
    ASSERT_EQ(b.first_sample, first) << "block " << k;
    ASSERT_EQ(p.timestamp(), std::llround(static_cast<double>(first) * 1e6 / 16000.0)) << "block " << k;
    ASSERT_EQ(p.timestamp(), static_cast<Timestamp>(k) * 20'000);
    ASSERT_EQ(b.sample_rate, 16000);
    ASSERT_EQ(b.channels, 1);
    ASSERT_EQ(b.frames(), 320);
    ASSERT_EQ(b.overflows, 0u) << "block " << k;
    ASSERT_EQ(p.entry_ns(), b.capture_ns) << "latency is measured from the capture time";
    if (k > 0) {
      const std::int64_t step = b.capture_ns - c.packets[k - 1].get<AudioBlock>().capture_ns;
      ASSERT_NEAR(static_cast<double>(step), 20e6, 1.0) << "block " << k;
    }
  }
  // The anchor is a moment on CLOCK_MONOTONIC around the first read (less what ALSA had buffered).
  const std::int64_t c0 = c.packets[0].get<AudioBlock>().capture_ns;
  EXPECT_GT(c0, before - 1'000'000'000);
  EXPECT_LT(c0, monotonic_now_ns());
  EXPECT_NE(said.find("node 'node' (portaudio_input): 0 overflows, " + std::to_string(c.packets.size()) + " blocks"),
            std::string::npos)
      << said;
  EXPECT_EQ(said.find("ALSA lib"), std::string::npos) << said;
  EXPECT_EQ(said.find("jack server"), std::string::npos) << said;
}

// ---- pure parts ----

TEST(PortAudioClock, SampleTimesAreExactRoundedAndDriftFree) {
  for (std::int64_t n = 0; n < 200000; n += 7) {
    ASSERT_EQ(io::sample_time_us(n, 16000), std::llround(static_cast<double>(n) * 1e6 / 16000.0)) << n;
    ASSERT_EQ(io::sample_time_us(n, 44100), std::llround(static_cast<double>(n) * 1e6 / 44100.0)) << n;
    ASSERT_EQ(io::sample_time_ns(n, 44100), std::llround(static_cast<double>(n) * 1e9 / 44100.0)) << n;
  }
  EXPECT_EQ(io::sample_time_us(1, 44100), 23);  // 22.68 µs
  EXPECT_EQ(io::sample_time_us(320, 16000), 20'000);
  // A year at 48 kHz: still exact (n · 1e9 alone would overflow int64 after ~2 days).
  const std::int64_t year = 48000LL * 86400 * 365;
  EXPECT_EQ(io::sample_time_us(year, 48000), 86400LL * 365 * 1'000'000);
  EXPECT_EQ(io::sample_time_ns(year + 1, 48000), 86400LL * 365 * 1'000'000'000 + 20833);
  // Consecutive blocks of 882 at 44.1 kHz are exactly 20 ms apart, however far in.
  for (std::int64_t k : {0LL, 1LL, 1000LL, 10'000'000LL}) {
    EXPECT_EQ(io::sample_time_us((k + 1) * 882, 44100) - io::sample_time_us(k * 882, 44100), 20'000);
  }
}

TEST(PortAudioClock, OverflowGapsAreSkippedOnlyWhenAtLeastHalfABlock) {
  // predicted 1.000 s; observed later by 100 ms at 16 kHz = 1600 frames lost
  EXPECT_EQ(io::frames_lost_in_overflow(1'100'000'000, 1'000'000'000, 16000, 320), 1600);
  EXPECT_EQ(io::frames_lost_in_overflow(1'010'000'000, 1'000'000'000, 16000, 320), 160);  // exactly half
  EXPECT_EQ(io::frames_lost_in_overflow(1'009'000'000, 1'000'000'000, 16000, 320), 0);    // jitter
  EXPECT_EQ(io::frames_lost_in_overflow(900'000'000, 1'000'000'000, 16000, 320), 0);      // early: never back
}

std::vector<io::AudioDeviceInfo> some_devices() {
  auto dev = [](int i, std::string name, int in, int out, double rate) {
    io::AudioDeviceInfo d;
    d.index = i;
    d.name = std::move(name);
    d.host_api = "ALSA";
    d.max_input_channels = in;
    d.max_output_channels = out;
    d.default_sample_rate = rate;
    return d;
  };
  std::vector<io::AudioDeviceInfo> v{dev(0, "HDA Intel PCH: ALC892 Analog (hw:0,0)", 2, 2, 44100),
                                     dev(1, "HDA Intel PCH: HDMI 0 (hw:0,3)", 0, 8, 44100),
                                     dev(2, "USB Audio: Webcam Mic (hw:1,0)", 1, 0, 16000),
                                     dev(3, "sysdefault", 128, 128, 48000), dev(4, "default", 128, 128, 48000)};
  v[4].default_input = v[4].default_output = true;
  return v;
}

TEST(PortAudioDevices, FindsByDefaultIndexExactNameAndUniqueSubstring) {
  const auto d = some_devices();
  std::string err;
  EXPECT_EQ(io::find_device(d, "", io::AudioDirection::kInput, err), 4);
  EXPECT_EQ(io::find_device(d, "2", io::AudioDirection::kInput, err), 2);
  EXPECT_EQ(io::find_device(d, "webcam", io::AudioDirection::kInput, err), 2);  // any case
  EXPECT_EQ(io::find_device(d, "HW:1,0", io::AudioDirection::kInput, err), 2);
  EXPECT_EQ(io::find_device(d, "DEFAULT", io::AudioDirection::kInput, err), 4);  // exact beats "sysdefault"
  EXPECT_EQ(io::find_device(d, "hdmi", io::AudioDirection::kOutput, err), 1);
  EXPECT_TRUE(err.empty()) << err;
}

TEST(PortAudioDevices, MissingAmbiguousAndWrongDirectionSayWhyAndListTheInputs) {
  const auto d = some_devices();
  const std::string inputs =
      "input devices:\n"
      "  [0] HDA Intel PCH: ALC892 Analog (hw:0,0): ALSA, 2 in, default 44100 Hz\n"
      "  [2] USB Audio: Webcam Mic (hw:1,0): ALSA, 1 in, default 16000 Hz\n"
      "  [3] sysdefault: ALSA, 128 in, default 48000 Hz\n"
      "  [4] default: ALSA, 128 in, default 48000 Hz (default input)";
  std::string err;
  EXPECT_EQ(io::find_device(d, "nosuchmic", io::AudioDirection::kInput, err), -1);
  EXPECT_EQ(err, "no audio input device matches 'nosuchmic'; " + inputs);
  EXPECT_EQ(io::find_device(d, "hda", io::AudioDirection::kInput, err), 0);  // HDMI has no input: unique
  EXPECT_EQ(io::find_device(d, "hw:", io::AudioDirection::kInput, err), -1);
  EXPECT_EQ(err, "'hw:' matches 2 audio input devices ('HDA Intel PCH: ALC892 Analog (hw:0,0)', 'USB Audio: Webcam "
                 "Mic (hw:1,0)'): give the exact name or the index; " + inputs);
  EXPECT_EQ(io::find_device(d, "1", io::AudioDirection::kInput, err), -1);
  EXPECT_EQ(err, "audio device 1 ('HDA Intel PCH: HDMI 0 (hw:0,3)') has no input channels; " + inputs);
  EXPECT_EQ(io::find_device(d, "9", io::AudioDirection::kInput, err), -1);
  EXPECT_EQ(err, "no audio device 9; " + inputs);
  EXPECT_EQ(io::find_device({}, "", io::AudioDirection::kInput, err), -1);
  EXPECT_EQ(err, "no default audio input device; input devices:\n"
                 "  (none: PortAudio sees no audio input device: no sound card, or no ALSA capture PCM)");
}

// ---- the real PortAudio path ----

TEST(PortAudioInput, CapturesRealSpeechSampleExactFromAFakeMic) {
  REQUIRE_FRESH_PORTAUDIO();
  MOODFLOW_SHARED_DATA(wav, "speech/codec2/speech_orig_16k.wav");
  int rate = 0, channels = 0;
  auto speech = read_wav_s16(wav, rate, channels);
  ASSERT_TRUE(speech) << wav << " is not a 16-bit PCM WAV";
  ASSERT_EQ(rate, 16000);
  ASSERT_EQ(speech->size(), 172800u);  // 10.8 s, 540 blocks of 20 ms
  expect_faithful_capture(*speech);
}

TEST(PortAudioInput, CapturesTheCommittedSpeechFixtureSampleExact) {
  REQUIRE_FRESH_PORTAUDIO();
  const auto speech = read_raw_s16(test::fixture("audio/speech_16k_s16le.raw"));
  ASSERT_EQ(speech.size(), 24000u);  // 1.5 s, 75 blocks
  expect_faithful_capture(speech);
}

TEST(PortAudioInput, TwoChannelsComeInterleaved) {
  REQUIRE_FRESH_PORTAUDIO();
  const auto expected = to_float(read_raw_s16(test::fixture("audio/speech_16k_s16le.raw")));
  FakeAlsa fake(expected);  // the same bytes read as stereo frames (L R L R ...)
  ::testing::internal::CaptureStderr();
  Capture c = capture("channels = 2\nblock_frames = 160", expected.size());
  ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(c.status) << c.status.to_string();
  ASSERT_EQ(c.packets.size(), 75u);
  EXPECT_TRUE(std::equal(expected.begin(), expected.end(), c.samples.begin()));
  for (std::size_t k = 0; k < c.packets.size(); ++k) {
    const auto& b = c.packets[k].get<AudioBlock>();
    ASSERT_EQ(b.channels, 2);
    ASSERT_EQ(b.frames(), 160);
    ASSERT_EQ(b.first_sample, static_cast<std::int64_t>(k) * 160);
    ASSERT_EQ(c.packets[k].timestamp(), static_cast<Timestamp>(k) * 10'000);
  }
}

TEST(PortAudioInput, AMissingDeviceFailsToOpenNamingItAndListingTheInputs) {
  REQUIRE_FRESH_PORTAUDIO();
  FakeAlsa fake(std::vector<float>(1600, 0.0f));
  std::string inputs;
  {
    io::PaSession s;
    ASSERT_TRUE(s.ok()) << s.error();
    inputs = io::describe_devices(s.devices(), io::AudioDirection::kInput);
  }
  EXPECT_NE(inputs.find("] moodflow_mic: ALSA"), std::string::npos) << inputs;
  EXPECT_NE(inputs.find("] default: ALSA"), std::string::npos) << inputs;
  inputs.pop_back();  // the final newline
  auto h = testing::NodeHarness::create("portaudio_input", "device = \"nosuchmic\"", RunMode::kLive);
  ASSERT_TRUE(h) << h.status().message();
  Status st = (*h)->open();
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message(), "no audio input device matches 'nosuchmic'; input devices:\n" + inputs);
  EXPECT_TRUE((*h)->close());
  EXPECT_EQ(io::PaSession::live_sessions(), 0);

  // By a part of its name, any case, the fake mic opens.
  ::testing::internal::CaptureStderr();
  Capture c = capture("device = \"MOODFLOW_M\"", 320);
  const std::string said = ::testing::internal::GetCapturedStderr();
  EXPECT_TRUE(c.status) << c.status.to_string();
  EXPECT_NE(said.find("] moodflow_mic (ALSA), 16000 Hz"), std::string::npos) << said;
}

TEST(PortAudioInput, ARateTheRawFileWasNotMadeAtIsServedAsIsUnlessALSAIsToldTheFileRate) {
  REQUIRE_FRESH_PORTAUDIO();
  const auto expected = to_float(read_raw_s16(test::fixture("audio/speech_16k_s16le.raw")));
  {
    // A raw file has no rate: asked for 44100 Hz, ALSA's file plugin serves the 16 kHz samples at 44100
    // (the speech comes 2.76× fast), and the blocks are stamped at 44100 by sample count.
    FakeAlsa fake(expected);
    ::testing::internal::CaptureStderr();
    Capture c = capture("sample_rate = 44100.0\nblock_frames = 882", expected.size());
    ::testing::internal::GetCapturedStderr();
    ASSERT_TRUE(c.status) << c.status.to_string();
    EXPECT_TRUE(std::equal(expected.begin(), expected.end(), c.samples.begin()));
    ASSERT_GE(c.packets.size(), 2u);
    EXPECT_EQ(c.packets[1].get<AudioBlock>().sample_rate, 44100);
    EXPECT_EQ(c.packets[1].timestamp(), 20'000);
    EXPECT_EQ(c.packets[1].get<AudioBlock>().first_sample, 882);
  }
  {
    // Told the file is 16 kHz (plug's slave rate), ALSA resamples to the 44100 Hz asked for: the stream
    // opens at 44100 and is stamped so. The content is not compared here: behind plug's rate converter
    // the file plugin loses periods (see FakeAlsa), which a real card does not.
    FakeAlsa fake(expected, "rate 16000 format FLOAT_LE channels 1");
    ::testing::internal::CaptureStderr();
    Capture c = capture("sample_rate = 44100.0\nblock_frames = 882", 10 * 882);
    ::testing::internal::GetCapturedStderr();
    ASSERT_TRUE(c.status) << c.status.to_string();
    ASSERT_EQ(c.packets.size(), 10u);
    for (std::size_t k = 0; k < c.packets.size(); ++k) {
      EXPECT_EQ(c.packets[k].timestamp(), static_cast<Timestamp>(k) * 20'000);
      EXPECT_EQ(c.packets[k].get<AudioBlock>().sample_rate, 44100);
    }
    double energy = 0;
    for (float x : c.samples) energy += static_cast<double>(x) * x;
    EXPECT_GT(std::sqrt(energy / static_cast<double>(c.samples.size())), 0.01);  // speech, not silence
  }
  // A rate that is not a whole number of Hz cannot stamp AudioBlocks (int sample_rate).
  auto h = testing::NodeHarness::create("portaudio_input", "sample_rate = 44100.5", RunMode::kLive);
  ASSERT_TRUE(h);
  Status st = (*h)->open();
  EXPECT_EQ(st.to_string(), "invalid argument: sample_rate must be a whole number of Hz, not 44100.5");
}

TEST(PortAudioInput, ALiveGraphStopsPromptlyWhenInterrupted) {
  REQUIRE_FRESH_PORTAUDIO();
  FakeAlsa fake(to_float(read_raw_s16(test::fixture("audio/speech_16k_s16le.raw"))));
  Diagnostics d;
  auto g = load_graph_string(R"(mode = "live"
[[node]]
id = "mic"
type = "portaudio_input"
[[node]]
id = "sink"
type = "null_sink"
in = { in = "mic.audio" }
)",
                             "mic.toml", {}, d);
  ASSERT_TRUE(g) << d.format();
  std::atomic<bool> stop{false};
  RunOptions o;
  o.interrupt = &stop;
  std::chrono::steady_clock::time_point stopped_at;
  std::thread killer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    stopped_at = std::chrono::steady_clock::now();
    stop = true;
  });
  ::testing::internal::CaptureStderr();
  RunReport rep = run_graph(*g, o);
  const auto done = std::chrono::steady_clock::now();
  ::testing::internal::GetCapturedStderr();
  killer.join();
  EXPECT_TRUE(rep.errors.empty()) << (rep.errors.empty() ? "" : rep.errors[0].format());
  EXPECT_LT(std::chrono::duration<double>(done - stopped_at).count(), 1.0);
  std::uint64_t emitted = 0;
  for (const auto& n : rep.stats.nodes) {
    if (n.id == "mic") emitted = n.emitted;
  }
  EXPECT_GT(emitted, 75u);  // the unpaced fake mic runs far ahead of real time
  EXPECT_EQ(io::PaSession::live_sessions(), 0);
}

// Plays the first `blocks` blocks of 320 frames of the speech fixture through a portaudio_output with `params` on the
// fake speaker; returns what the speaker got, and in `said` what the node printed. Empty when a step failed.
std::vector<float> play_speech(const std::string& params, const std::vector<float>& speech, std::int64_t blocks, std::string& said) {
  const std::int64_t n = 320;
  FakeAlsa fake(std::vector<float>(1600, 0.0f));
  {
    auto h = testing::NodeHarness::create("portaudio_output", params, RunMode::kLive);
    EXPECT_TRUE(h) << h.status().message();
    if (!h) return {};
    auto& node = **h;
    ::testing::internal::CaptureStderr();
    bool ok = node.open().is_ok();
    for (std::int64_t k = 0; ok && k < blocks; ++k) {
      AudioBlock b;
      b.sample_rate = 16000;
      b.first_sample = k * n;
      b.samples.assign(speech.begin() + k * n, speech.begin() + (k + 1) * n);
      node.push<AudioBlock>("audio", io::sample_time_us(k * n, 16000), std::move(b));
      ok = node.run().is_ok();
    }
    ok = ok && node.finish().is_ok();
    ok = node.close().is_ok() && ok;
    said = ::testing::internal::GetCapturedStderr();
    EXPECT_TRUE(ok) << said;
    if (!ok) return {};
  }
  EXPECT_EQ(io::PaSession::live_sessions(), 0);
  std::ifstream f(fake.speaker(), std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::vector<float> played(bytes.size() / sizeof(float));
  std::memcpy(played.data(), bytes.data(), played.size() * sizeof(float));
  return played;
}

// The speaker got `delay_frames` of silence, then the first `frames` samples of the speech exactly.
void expect_delayed(const std::vector<float>& played, const std::vector<float>& speech, std::int64_t frames, std::int64_t delay_frames) {
  ASSERT_GE(played.size(), static_cast<std::size_t>(delay_frames + frames));
  EXPECT_TRUE(std::all_of(played.begin(), played.begin() + delay_frames, [](float v) { return v == 0.0f; }));
  EXPECT_TRUE(std::equal(speech.begin(), speech.begin() + frames, played.begin() + delay_frames));
}

TEST(PortAudioOutput, PlaysEveryBlockToTheDevice) {
  REQUIRE_FRESH_PORTAUDIO();
  const auto speech = to_float(read_raw_s16(test::fixture("audio/speech_16k_s16le.raw")));
  std::string said;
  const std::vector<float> played = play_speech("", speech, 75, said);  // the default output
  EXPECT_NE(said.find("node 'node' (portaudio_output): [") , std::string::npos) << said;
  EXPECT_NE(said.find("1.500 s played, 0 frames dropped"), std::string::npos) << said;
  ASSERT_GE(played.size(), speech.size());
  const long off = alignment(played, speech);
  EXPECT_EQ(off, 0);
  ASSERT_GE(off, 0);
  EXPECT_TRUE(std::equal(speech.begin(), speech.end(), played.begin() + off));
}

// delay: the device gets the delay's silence first, then every sample exactly, the last `delay` seconds when the
// input ends.
TEST(PortAudioOutput, DelayPlaysEverySampleThatMuchLater) {
  REQUIRE_FRESH_PORTAUDIO();
  const auto speech = to_float(read_raw_s16(test::fixture("audio/speech_16k_s16le.raw")));
  const std::int64_t blocks = 75, n = 320, delay_frames = 4000;  // 0.25 s at 16 kHz
  std::string said;
  const std::vector<float> played = play_speech("delay = 0.25", speech, blocks, said);
  EXPECT_NE(said.find("1.750 s played, 0 frames dropped (the first 0.250 s the delay's silence)"), std::string::npos) << said;
  expect_delayed(played, speech, blocks * n, delay_frames);
}

// A delay shorter than a block (160 frames against blocks of 320): the same, through the delay line's other branch.
TEST(PortAudioOutput, DelayShorterThanABlock) {
  REQUIRE_FRESH_PORTAUDIO();
  const auto speech = to_float(read_raw_s16(test::fixture("audio/speech_16k_s16le.raw")));
  const std::int64_t blocks = 75, n = 320, delay_frames = 160;  // 0.01 s at 16 kHz
  std::string said;
  const std::vector<float> played = play_speech("delay = 0.01", speech, blocks, said);
  expect_delayed(played, speech, blocks * n, delay_frames);
}

TEST(PortAudioOutput, AMissingDeviceFailsToOpen) {
  REQUIRE_FRESH_PORTAUDIO();
  FakeAlsa fake(std::vector<float>(1600, 0.0f));
  auto h = testing::NodeHarness::create("portaudio_output", "device = \"nosuchspeaker\"", RunMode::kLive);
  ASSERT_TRUE(h);
  Status st = (*h)->open();
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message().rfind("no audio output device matches 'nosuchspeaker'; output devices:\n", 0), 0u)
      << st.message();
  EXPECT_NE(st.message().find("] moodflow_speaker: ALSA"), std::string::npos) << st.message();
  EXPECT_TRUE((*h)->close());
}

TEST(PortAudioDevices, ListingNamesTheFakeMicAndProbingPrintsNothing) {
  REQUIRE_FRESH_PORTAUDIO();
  if (!fs::exists(kSystemAlsaConf)) GTEST_SKIP() << "needs ALSA's " << kSystemAlsaConf;
  FakeAlsa fake(std::vector<float>(1600, 0.0f), "", /*with_system_conf=*/true);
  // The system alsa.conf names many PCMs that need a card (front, surround51, hdmi, ...), and PortAudio's
  // JACK host API looks for a JACK server: both used to fill stderr at Pa_Initialize.
  ::testing::internal::CaptureStderr();
  const std::string listing = io::list_audio_inputs();
  const std::string said = ::testing::internal::GetCapturedStderr();
  EXPECT_EQ(said, "");
  EXPECT_EQ(listing.rfind("audio inputs (PortAudio 19.", 0), 0u) << listing;
  EXPECT_NE(listing.find("] moodflow_mic: ALSA, "), std::string::npos) << listing;
  EXPECT_NE(listing.find("(default input)\n"), std::string::npos) << listing;
  // What would have been printed is kept.
  bool alsa = false;
  for (const auto& m : io::PaSession::probe_messages()) alsa = alsa || m.rfind("ALSA lib ", 0) == 0;
  EXPECT_TRUE(alsa);
}

}  // namespace
}  // namespace moodflow
