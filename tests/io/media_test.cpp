// Media files against an independent reference, ffprobe/ffmpeg (FFmpeg's own command-line tools): frame
// counts and presentation timestamps, audio sample counts; record -> replay round trips (bit-exact
// with FFV1 and float WAV); resampling and mix-down against known signals; bad input with its messages.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "common/data.hpp"
#include "moodflow/graph.hpp"
#include "moodflow/runtime.hpp"
#include "moodflow/testing/harness.hpp"
#include "io/model/audio_reader.hpp"
#include "io/model/av_reader.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {
namespace {

namespace fs = std::filesystem;
using testing::NodeHarness;

std::string sh(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof(buf), p)) out.append(buf, n);
  pclose(p);
  return out;
}

bool have_ffprobe() { return std::system("ffprobe -version > /dev/null 2>&1") == 0; }

// Adds ../shared/data/REL to `files` when it is there, and says so when it is not (that file is then not checked;
// the shipped fixture still is), so a renamed or missing data file shows in the test's output.
void add_shared(std::vector<fs::path>& files, const std::string& rel) {
  const fs::path f = test::shared_data_dir() / rel;
  if (fs::exists(f)) {
    files.push_back(f);
  } else {
    std::printf("../shared/data/%s not here: not checked (the fixture is)\n", rel.c_str());
  }
}

// ffprobe's presentation times of every video frame, in µs from the container's start.
std::vector<Timestamp> ffprobe_video_pts(const fs::path& f) {
  const double start = std::atof(sh("ffprobe -v error -show_entries format=start_time -of csv=p=0 '" + f.string() + "'").c_str());
  std::istringstream ss(sh("ffprobe -v error -select_streams v:0 -show_entries frame=best_effort_timestamp_time -of csv=p=0 '" +
                           f.string() + "'"));
  std::vector<Timestamp> v;
  for (std::string line; std::getline(ss, line);) {
    if (!line.empty() && line != "N/A") v.push_back(static_cast<Timestamp>(std::llround((std::atof(line.c_str()) - start) * 1e6)));
  }
  return v;
}

// Decoded audio sample frames at the stream's own rate, per ffprobe.
long long ffprobe_audio_samples(const fs::path& f) {
  std::istringstream ss(sh("ffprobe -v error -select_streams a:0 -show_entries frame=nb_samples -of csv=p=0 '" + f.string() + "'"));
  long long n = 0;
  for (std::string line; std::getline(ss, line);) n += std::atoll(line.c_str());
  return n;
}

std::unique_ptr<NodeHarness> source(const std::string& type, const std::string& params) {
  auto h = NodeHarness::create(type, params);
  EXPECT_TRUE(h) << h.status().message();
  if (!h) return nullptr;
  Status st = (*h)->open();
  EXPECT_TRUE(st.is_ok()) << st.to_string();
  return st.is_ok() ? std::move(*h) : nullptr;
}

// Runs a source until it ends (or fails); returns the final status.
Status drain(NodeHarness& h, int max_calls = 1'000'000) {
  for (int i = 0; i < max_calls; ++i) {
    Status st = h.run();
    if (!st.is_ok()) return st;
  }
  return internal_error("source did not end");
}

void expect_video_matches_ffprobe(const fs::path& f, const std::string& type) {
  auto h = source(type, "path = \"" + f.string() + "\"" + (type == "media_file" ? "\ndecode_audio = false" : ""));
  ASSERT_TRUE(h);
  ASSERT_TRUE(drain(*h).is_end_of_stream());
  const auto want = ffprobe_video_pts(f);
  const auto& got = h->output("frames");
  ASSERT_EQ(got.size(), want.size()) << f;
  for (std::size_t i = 0; i < want.size(); ++i) {
    ASSERT_NEAR(static_cast<double>(got[i].timestamp()), static_cast<double>(want[i]), 1000.0) << f << " frame " << i;
    ASSERT_EQ(got[i].get<VideoFrame>().index, static_cast<std::int64_t>(i));
  }
}

TEST(VideoFile, FixtureFramesAndTimestampsEqualFfprobe) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  expect_video_matches_ffprobe(test::fixture("media/crema1001_neu.mp4"), "video_file");
  expect_video_matches_ffprobe(test::fixture("media/crema1001_neu.mp4"), "media_file");
}

TEST(VideoFile, RealClipsFramesAndTimestampsEqualFfprobe) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  MOODFLOW_SHARED_DATA(crema, "crema-d/actor1001/video/1001_DFA_NEU_XX.flv");
  MOODFLOW_SHARED_DATA(mead, "mead/M030/video/M030_front_happy_level3_001.mp4");
  MOODFLOW_SHARED_DATA(grid, "grid/bbaf2n.mpg");
  MOODFLOW_SHARED_DATA(hdtf, "hdtf/video/feifeili_clip1.mp4");
  for (const auto& f : {crema, mead, grid, hdtf}) {
    SCOPED_TRACE(f.string());
    expect_video_matches_ffprobe(f, "video_file");
    expect_video_matches_ffprobe(f, "media_file");
  }
}

TEST(VideoFile, OpenCvBackendDecodesEveryFrame) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  std::vector<fs::path> files{test::fixture("media/crema1001_neu.mp4")};
  for (const char* rel : {"mead/M030/video/M030_front_happy_level3_001.mp4", "grid/bbaf2n.mpg"}) add_shared(files, rel);
  for (const auto& f : files) {
    auto h = source("video_file", "path = \"" + f.string() + "\"\nbackend = \"opencv\"\nwidth = 128\ncolor = \"gray\"");
    ASSERT_TRUE(h);
    ASSERT_TRUE(drain(*h).is_end_of_stream());
    const auto& out = h->output("frames");
    EXPECT_EQ(out.size(), ffprobe_video_pts(f).size()) << f;
    ASSERT_FALSE(out.empty());
    EXPECT_EQ(out[0].get<VideoFrame>().width, 128);
    EXPECT_EQ(out[0].get<VideoFrame>().format, PixelFormat::kGray8);
    for (std::size_t i = 1; i < out.size(); ++i) ASSERT_GT(out[i].timestamp(), out[i - 1].timestamp());
  }
}

TEST(VideoFile, StartStopAndLoop) {
  const fs::path f = test::fixture("media/crema1001_neu.mp4");
  auto h = source("video_file", "path = \"" + f.string() + "\"\nstart = 0.5\nstop = 1.0");
  ASSERT_TRUE(h);
  ASSERT_TRUE(drain(*h).is_end_of_stream());
  const auto& out = h->output("frames");
  ASSERT_EQ(out.size(), 15u);  // 29.97 fps: the frames at 0.5 .. 0.968 s
  EXPECT_NEAR(static_cast<double>(out[0].timestamp()), 0.0, 20000.0);  // re-based to start
  auto l = source("video_file", "path = \"" + f.string() + "\"\nloop = true");
  ASSERT_TRUE(l);
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(l->run().is_ok());
  const auto& lo = l->output("frames");
  ASSERT_EQ(lo.size(), 100u);  // 36 frames a pass: into the third pass
  for (std::size_t i = 1; i < lo.size(); ++i) {
    const Timestamp d = lo[i].timestamp() - lo[i - 1].timestamp();
    ASSERT_NEAR(static_cast<double>(d), 33366.0, 200.0) << "frame " << i;
    // The first frame of each pass (36 frames) is marked as a restart, and no other; the pixels repeat the first pass.
    const auto& fr = lo[i].get<VideoFrame>();
    EXPECT_EQ(lo[i].restart(), i % 36 == 0) << "frame " << i;
    EXPECT_EQ(fr.index, static_cast<std::int64_t>(i));
    if (i >= 36) {
      EXPECT_TRUE(fr.pixels == lo[i % 36].get<VideoFrame>().pixels) << "frame " << i;
    }
  }
  EXPECT_FALSE(lo[0].restart());
}

TEST(MediaFile, AudioSampleCountsEqualFfprobeAndShareTheVideoTimeBase) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  std::vector<fs::path> files{test::fixture("media/crema1001_neu.mp4")};
  for (const char* rel : {"crema-d/actor1001/video/1001_DFA_NEU_XX.flv", "grid/bbaf2n.mpg"}) add_shared(files, rel);
  for (const auto& f : files) {
    SCOPED_TRACE(f.string());
    auto h = source("media_file", "path = \"" + f.string() + "\"\nsample_rate = 0\nblock_frames = 441");
    ASSERT_TRUE(h);
    ASSERT_TRUE(drain(*h).is_end_of_stream());
    const auto& blocks = h->output("audio");
    ASSERT_FALSE(blocks.empty());
    long long samples = 0;
    const auto& b0 = blocks[0].get<AudioBlock>();
    const Timestamp start = blocks[0].timestamp();
    for (const auto& p : blocks) {
      const auto& b = p.get<AudioBlock>();
      ASSERT_EQ(b.first_sample, samples);
      ASSERT_EQ(p.timestamp(), start + static_cast<Timestamp>(std::llround(samples * 1e6 / b.sample_rate)));
      samples += b.frames();
    }
    EXPECT_EQ(samples, ffprobe_audio_samples(f));
    // One time base: the first audio block sits where ffprobe puts the first audio frame.
    const double a0 = std::atof(sh("ffprobe -v error -select_streams a:0 -show_entries frame=best_effort_timestamp_time "
                                   "-read_intervals %+#1 -of csv=p=0 '" + f.string() + "'").c_str());
    const double s0 = std::atof(sh("ffprobe -v error -show_entries format=start_time -of csv=p=0 '" + f.string() + "'").c_str());
    EXPECT_NEAR(static_cast<double>(start), (a0 - s0) * 1e6, 1.0);
    EXPECT_EQ(b0.channels, 1);
    EXPECT_FALSE(h->output("frames").empty());
  }
}

TEST(AudioFile, ResamplesAndMixesDownAKnownSignal) {
  // A 440 Hz tone on the left channel only, at 44.1 kHz: mono is half of it, and at 16 kHz its
  // frequency and length are unchanged.
  const fs::path dir = fs::temp_directory_path() / "moodflow_audio_test";
  fs::create_directories(dir);
  const std::string wav = (dir / "tone.wav").string();
  ASSERT_EQ(std::system(("sox -n -r 44100 -c 2 -b 16 '" + wav + "' synth 1.0 sine 440 remix 1 0 2>/dev/null").c_str()), 0)
      << "sox (Debian sox) is needed";
  auto h = source("audio_file", "path = \"" + wav + "\"\nsample_rate = 16000\nblock_frames = 160");
  ASSERT_TRUE(h);
  ASSERT_TRUE(drain(*h).is_end_of_stream());
  std::vector<float> s;
  long long first = 0;
  for (const auto& p : h->output("audio")) {
    const auto& b = p.get<AudioBlock>();
    ASSERT_EQ(b.first_sample, first);
    ASSERT_EQ(p.timestamp(), static_cast<Timestamp>(std::llround(first * 1e6 / 16000)));
    ASSERT_EQ(b.sample_rate, 16000);
    s.insert(s.end(), b.samples.begin(), b.samples.end());
    first += b.frames();
  }
  EXPECT_NEAR(static_cast<double>(s.size()), 16000.0, 2.0);
  // Amplitude: sox's sine is full scale; mono = (L + 0) / 2.
  float peak = 0;
  for (std::size_t i = 1000; i < s.size() - 1000; ++i) peak = std::max(peak, std::fabs(s[i]));
  EXPECT_NEAR(peak, 0.5, 0.02);
  // Frequency: zero crossings over the middle 0.5 s.
  int crossings = 0;
  for (std::size_t i = 4001; i < 12000; ++i) crossings += (s[i - 1] < 0) != (s[i] < 0);
  EXPECT_NEAR(crossings, 440, 2);
}

TEST(AudioFile, SampleCountsOfRealSpeech) {
  const fs::path f = test::fixture("media/crema1001_hap_stereo44k.wav");
  auto h = source("audio_file", "path = \"" + f.string() + "\"\nsample_rate = 0");
  ASSERT_TRUE(h);
  ASSERT_TRUE(drain(*h).is_end_of_stream());
  long long n = 0;
  for (const auto& p : h->output("audio")) n += p.get<AudioBlock>().frames();
  EXPECT_EQ(n, 44100);  // 1.0 s at the file's own rate, per ffmpeg's cut
}

TEST(AudioFile, RateMismatchWithoutResamplingIsAClearError) {
  const fs::path f = test::fixture("media/crema1001_hap_stereo44k.wav");
  auto h = NodeHarness::create("audio_file", "path = \"" + f.string() + "\"\nresample = false");
  ASSERT_TRUE(h);
  Status st = (*h)->open();
  EXPECT_EQ(st.message(), f.string() + ": the file is 44100 Hz but the graph wants 16000 Hz (set resample = true to convert)");
}

Graph graph(const std::string& text) {
  Diagnostics d;
  auto g = load_graph_string(text, "test.toml", {}, d);
  EXPECT_TRUE(g) << d.format();
  return g ? *g : Graph{};
}

TEST(Recorder, RecordThenReplayIsBitExactWithItsTimestamps) {
  const fs::path src = test::fixture("media/crema1001_neu.mp4");
  const fs::path dir = fs::temp_directory_path() / "moodflow_rec_test";
  fs::remove_all(dir);
  RunReport rep = run_graph(graph(R"(
[[node]]
id = "in"
type = "media_file"
path = ")" + src.string() + R"("
[[node]]
id = "rec"
type = "recorder"
dir = ")" + dir.string() + R"("
in = { video = "in.frames", audio = "in.audio" }
)"));
  ASSERT_TRUE(rep.errors.empty()) << rep.errors[0].format();
  auto orig = source("media_file", "path = \"" + src.string() + "\"");
  ASSERT_TRUE(orig);
  ASSERT_TRUE(drain(*orig).is_end_of_stream());
  auto back = source("recording", "dir = \"" + dir.string() + "\"");
  ASSERT_TRUE(back);
  ASSERT_TRUE(drain(*back).is_end_of_stream());
  for (const char* port : {"frames", "audio"}) {
    const auto& a = orig->output(port);
    const auto& b = back->output(port);
    ASSERT_EQ(a.size(), b.size()) << port;
    for (std::size_t i = 0; i < a.size(); ++i) {
      ASSERT_EQ(a[i].timestamp(), b[i].timestamp()) << port << " " << i;
      if (std::string(port) == "frames") {
        ASSERT_EQ(a[i].get<VideoFrame>().pixels, b[i].get<VideoFrame>().pixels) << "frame " << i << " not bit-exact";
      } else {
        ASSERT_EQ(a[i].get<AudioBlock>().samples, b[i].get<AudioBlock>().samples) << "block " << i;
      }
    }
  }
  // The files are valid for other tools too (without ffprobe that check cannot run: said, and the test skipped after
  // the round trip above, not passed).
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed: the recording's check by another tool not run";
  EXPECT_EQ(ffprobe_video_pts(dir / "video.mkv").size(), orig->output("frames").size());
  EXPECT_EQ(sh("ffprobe -v error -show_entries stream=codec_name -of csv=p=0 '" + (dir / "video.mkv").string() + "'"), "ffv1\n");
}

struct BadCase {
  std::string name, type, params, message;
};

TEST(BadMedia, ClearErrorsNamingTheFile) {
  const fs::path dir = fs::temp_directory_path() / "moodflow_bad_media";
  fs::create_directories(dir);
  const fs::path good = test::fixture("media/crema1001_neu.mp4");
  // Truncated: the first 40% of a real file; corrupt: a real file with a run of its bytes overwritten;
  // not media: a text file.
  {
    std::ifstream in(good, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(dir / "truncated.mp4", std::ios::binary) << bytes.substr(0, bytes.size() * 4 / 10);
    std::string corrupt = bytes;
    for (std::size_t i = corrupt.size() / 2; i < corrupt.size() / 2 + 4000; ++i) corrupt[i] = static_cast<char>(i * 7);
    std::ofstream(dir / "corrupt.mp4", std::ios::binary) << corrupt;
    std::ofstream(dir / "notes.mp4") << "this is not a video\n";
  }
  const std::string d = dir.string();
  const std::vector<BadCase> cases = {
      {"missing", "video_file", "path = \"" + d + "/nope.mp4\"", d + "/nope.mp4: no such file"},
      {"missing", "media_file", "path = \"" + d + "/nope.mp4\"", d + "/nope.mp4: no such file"},
      {"missing", "audio_file", "path = \"" + d + "/nope.wav\"", d + "/nope.wav: no such file"},
      {"not media", "video_file", "path = \"" + d + "/notes.mp4\"", d + "/notes.mp4: cannot open: Invalid data found when processing input"},
      {"not media", "video_file", "path = \"" + d + "/notes.mp4\"\nbackend = \"opencv\"",
       d + "/notes.mp4: not a video file FFmpeg can read (or no video stream)"},
      {"not media", "media_file", "path = \"" + d + "/notes.mp4\"", d + "/notes.mp4: cannot open: Invalid data found when processing input"},
      {"not audio", "audio_file", "path = \"" + d + "/notes.mp4\"", d + "/notes.mp4: not an audio file libsndfile can read"},
      {"truncated", "media_file", "path = \"" + d + "/truncated.mp4\"", "truncated.mp4"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name + " " + c.type);
    auto h = NodeHarness::create(c.type, c.params);
    ASSERT_TRUE(h);
    Status st = (*h)->open();
    if (st.is_ok()) st = drain(**h);
    ASSERT_FALSE(st.is_ok() || st.is_end_of_stream()) << "no error";
    EXPECT_NE(st.message().find(c.message), std::string::npos) << st.message();
  }
  // A corrupt file: frames up to the damage, then either the decoder conceals it (FFmpeg's H.264
  // decoder does) or a data-loss error naming the file and the time; never a crash.
  auto h = source("media_file", "path = \"" + d + "/corrupt.mp4\"");
  ASSERT_TRUE(h);
  Status st = drain(*h);
  if (!st.is_end_of_stream()) {
    EXPECT_EQ(st.code(), StatusCode::kDataLoss);
    EXPECT_NE(st.message().find("corrupt.mp4"), std::string::npos) << st.message();
  }
  EXPECT_FALSE(h->output("frames").empty());
}

// media_file on a video with no audio stream: the fixture's video alone (its audio dropped by ffmpeg, the video
// stream copied), and MEAD's cropped takes (which have none) when ../shared/data is there.
TEST(BadMedia, AFileWithoutAudioSaysSo) {
  if (std::system("ffmpeg -version > /dev/null 2>&1") != 0) GTEST_SKIP() << "ffmpeg (Debian ffmpeg) not installed";
  const fs::path dir = fs::temp_directory_path() / ("moodflow_noaudio_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path silent = dir / "video_only.mp4";
  ASSERT_EQ(std::system(("ffmpeg -v error -y -i '" + test::fixture("media/crema1001_neu.mp4").string() + "' -an -c:v copy '" +
                         silent.string() + "'").c_str()), 0);
  std::vector<fs::path> files{silent};
  add_shared(files, "mead/M030/video/M030_front_happy_level3_001.mp4");
  for (const auto& f : files) {
    auto h = NodeHarness::create("media_file", "path = \"" + f.string() + "\"");
    ASSERT_TRUE(h);
    EXPECT_EQ((*h)->open().message(), f.string() + ": the file has no audio stream");
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace moodflow

namespace moodflow {
namespace {

// The skew of every frame that lies within the audio's span (a video may run a frame past its audio).
std::vector<double> skews(const fs::path& csv) {
  std::ifstream f(csv);
  std::string line;
  std::getline(f, line);
  std::vector<std::array<double, 3>> rows;
  double last_audio = 0;
  while (std::getline(f, line)) {
    std::array<double, 3> r{};
    std::sscanf(line.c_str(), "%lf,%lf,%lf", &r[0], &r[1], &r[2]);
    rows.push_back(r);
    last_audio = std::max(last_audio, r[1]);
  }
  std::vector<double> v;
  for (const auto& r : rows) {
    if (r[0] <= last_audio + 20'000) v.push_back(r[2]);
  }
  return v;
}

TEST(AvSync, SkewAtAJoinIsWithinOneAudioBlock) {
  // One file's video and audio (media_file), and a video with its separate WAV (HDTF): each frame is
  // paired with the nearest 20 ms block; the pair's timestamps differ by at most half a block.
  std::vector<std::pair<std::string, std::string>> inputs{{test::fixture("media/crema1001_neu.mp4").string(), ""}};
  std::vector<fs::path> hdtf;
  add_shared(hdtf, "hdtf/video/feifeili_clip1.mp4");
  if (!hdtf.empty()) inputs.push_back({hdtf[0].string(), (test::shared_data_dir() / "hdtf/wav/feifeili_clip1.wav").string()});
  for (const auto& [video, wav] : inputs) {
    SCOPED_TRACE(video);
    const fs::path csv = fs::temp_directory_path() / "moodflow_skew.csv";
    std::string g = "[[node]]\nid = \"v\"\ntype = \"media_file\"\npath = \"" + video + "\"\n" +
                    (wav.empty() ? "" : "decode_audio = false\n[[node]]\nid = \"a\"\ntype = \"audio_file\"\npath = \"" + wav + "\"\n") +
                    "[[node]]\nid = \"skew\"\ntype = \"av_skew\"\nquiet = true\ncsv = \"" + csv.string() +
                    "\"\nin = { video = \"v.frames\", audio = \"" + (wav.empty() ? "v" : "a") + ".audio\" }\n";
    RunReport rep = run_graph(graph(g), {});
    ASSERT_TRUE(rep.errors.empty()) << rep.errors[0].format();
    const auto s = skews(csv);
    ASSERT_GT(s.size(), 20u);
    for (double x : s) ASSERT_LE(std::fabs(x), 10'000.0 + 1.0);
  }
}

TEST(AvSync, AudioSampleClockDoesNotDriftFromTheContainerTimestamps) {
  std::vector<fs::path> files{test::fixture("media/crema1001_neu.mp4")};
  for (const char* rel : {"crema-d/actor1001/video/1001_DFA_ANG_XX.flv", "grid/bbaf2n.mpg",
                          "mead/M030/with_audio/M030_sad_3_001_1080p.mp4"}) {
    add_shared(files, rel);
  }
  for (const auto& f : files) {
    media::AvOptions o;
    o.video = false;
    auto r = media::AvReader::open(f.string(), o);
    ASSERT_TRUE(r) << r.status().message();
    VideoFrame vf;
    std::vector<float> a;
    Timestamp vt, at;
    std::int64_t first;
    for (;;) {
      auto k = (*r)->next(vf, vt, a, first, at);
      ASSERT_TRUE(k) << k.status().message();
      if (*k == media::AvReader::Kind::kEnd) break;
    }
    // Over the whole file the sample clock stays within the stream's timestamp resolution (one tick of
    // its time base, and at least 1 ms: FLV stores milliseconds, and files remuxed from FLV keep that
    // jitter), plus two samples of rounding: nothing accumulates. The slope is printed for the README.
    const double tick = std::max((*r)->info().audio_tick_us, 1000.0);
    std::printf("audio clock of %s: offset range %.1f us, max |offset| %.1f us (time-base tick %.1f us), drift "
                "%.3f ms/hour\n",
                f.filename().c_str(), (*r)->audio_clock_range_us(), (*r)->audio_clock_max_offset_us(), tick,
                (*r)->audio_drift_ms_per_hour());
    EXPECT_LE((*r)->audio_clock_range_us(), tick + 2e6 / (*r)->info().audio_rate) << f;
  }
}

}  // namespace
}  // namespace moodflow

namespace moodflow {
namespace {

// Ctrl-C during a paced recording: the command drains and closes the recorder, so the video, the WAV
// and the timeline agree with each other and other tools read them, up to the last frame recorded.
TEST(Recorder, FilesAreCompleteAfterCtrlC) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  const fs::path dir = fs::temp_directory_path() / "moodflow_rec_sigint";
  fs::remove_all(dir);
  const fs::path g = fs::temp_directory_path() / "moodflow_rec_sigint.toml";
  std::ofstream(g) << "mode = \"paced\"\n[[node]]\nid = \"in\"\ntype = \"media_file\"\npath = \""
                   << test::fixture("performer/crema1001_ang.mp4").string()
                   << "\"\n[[node]]\nid = \"rec\"\ntype = \"recorder\"\ndir = \"" << dir.string()
                   << "\"\nin = { video = \"in.frames\", audio = \"in.audio\" }\n";
  // SIGINT once the recorder has written a few frames (polled, so a loaded machine cannot let the clip end first).
  const std::string cmd = std::string(MOODFLOW_BINARY) + " run '" + g.string() + "' > /dev/null 2>&1 & pid=$!; "
                          "for i in $(seq 1 400); do n=$(grep -c '^video,' '" + (dir / "timeline.csv").string() +
                          "' 2>/dev/null || true); [ \"${n:-0}\" -ge 8 ] && break; sleep 0.01; done; "
                          "kill -INT $pid; wait $pid; echo $?";
  const int rc = std::atoi(sh(cmd).c_str());
  EXPECT_EQ(rc, 130);  // interrupted, drained, closed
  std::ifstream tl(dir / "timeline.csv");
  std::string line;
  long video_rows = 0, audio_frames = 0;
  while (std::getline(tl, line)) {
    if (line.rfind("video,", 0) == 0) video_rows++;
    if (line.rfind("audio,", 0) == 0) audio_frames += std::atol(line.substr(line.rfind(',') + 1).c_str());
  }
  ASSERT_GT(video_rows, 5);
  EXPECT_LT(video_rows, 68);  // stopped before the end of the 2.3 s clip (68 frames)
  EXPECT_EQ(static_cast<long>(ffprobe_video_pts(dir / "video.mkv").size()), video_rows);
  const long wav_frames = std::atol(sh("soxi -s '" + (dir / "audio.wav").string() + "'").c_str());
  EXPECT_EQ(wav_frames, audio_frames);
}

// An audio stream whose channel layout changes mid-file (MP3s concatenated: stereo, mono, stereo — FFmpeg decodes
// it): every sample comes out, converted per frame (was a crash), as many as ffprobe decodes.
TEST(MediaFile, AudioWhoseChannelLayoutChangesMidFile) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  const fs::path dir = fs::temp_directory_path() / ("moodflow_layout_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string d = dir.string();
  ASSERT_EQ(std::system(("ffmpeg -v error -y -f lavfi -i sine=f=440:d=1:r=44100 -ac 2 -write_xing 0 -id3v2_version 0 '" + d + "/st.mp3' && "
                         "ffmpeg -v error -y -f lavfi -i sine=f=220:d=1:r=44100 -ac 1 -write_xing 0 -id3v2_version 0 '" + d + "/mo.mp3' && "
                         "cat '" + d + "/st.mp3' '" + d + "/mo.mp3' '" + d + "/st.mp3' > '" + d + "/mixed.mp3'").c_str()), 0);
  auto h = source("media_file", "path = \"" + d + "/mixed.mp3\"\ndecode_video = false");
  ASSERT_TRUE(h);
  const Status st = drain(*h);
  ASSERT_TRUE(st.is_end_of_stream()) << st.to_string();
  double got_s = 0;  // seconds of audio out (at the node's output rate)
  for (const auto& b : h->output("audio")) {
    const auto& a = b.get<AudioBlock>();
    got_s += static_cast<double>(a.frames()) / a.sample_rate;
    for (float v : a.samples) ASSERT_TRUE(std::isfinite(v));
  }
  const double want_s = static_cast<double>(ffprobe_audio_samples(dir / "mixed.mp3")) / 44100.0;
  EXPECT_GT(want_s, 2.9);
  EXPECT_NEAR(got_s, want_s, 0.01 * want_s);
  fs::remove_all(dir);
}

// NaN or inf in a float WAV: an error naming the file and the time (nothing downstream can use it).
TEST(AudioFile, ANonFiniteSampleIsAnErrorNamingFileAndTime) {
  const fs::path wav = fs::temp_directory_path() / ("moodflow_nan_" + std::to_string(::getpid()) + ".wav");
  {
    auto w = media::WavWriter::open(wav.string(), 16000, 1, true);
    ASSERT_TRUE(w) << w.status().message();
    std::vector<float> s(16000);
    for (std::size_t i = 0; i < s.size(); ++i) s[i] = 0.1f * std::sin(0.05f * static_cast<float>(i));
    s[8000] = std::nanf("");
    ASSERT_TRUE((*w)->write(s.data(), static_cast<std::int64_t>(s.size())).is_ok());
    ASSERT_TRUE((*w)->close().is_ok());
  }
  for (const std::string type : {"audio_file", "media_file"}) {
    SCOPED_TRACE(type);
    auto h = source(type, "path = \"" + wav.string() + "\"" + (type == "media_file" ? "\ndecode_video = false" : ""));
    ASSERT_TRUE(h);
    const Status st = drain(*h);
    ASSERT_FALSE(st.is_ok() || st.is_end_of_stream()) << "no error";
    EXPECT_NE(st.message().find(wav.string()), std::string::npos) << st.message();
    EXPECT_NE(st.message().find("t=0.500"), std::string::npos) << st.message();
  }
  fs::remove(wav);
}

// A file cut short whose packets still end cleanly (an MKV copied in part): the frames before the cut, and a note
// naming the file and both times; a whole file has no note.
TEST(BadMedia, AFileCutShortIsNamed) {
  if (!have_ffprobe()) GTEST_SKIP() << "ffprobe (Debian ffmpeg) not installed";
  const fs::path dir = fs::temp_directory_path() / ("moodflow_cut_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path whole = dir / "whole.mkv", cut = dir / "cut.mkv";
  ASSERT_EQ(std::system(("ffmpeg -v error -y -i '" + test::fixture("media/crema1001_neu.mp4").string() + "' -c:v ffv1 -an '" + whole.string() + "'").c_str()), 0);
  {
    std::ifstream in(whole, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  for (const auto& [file, truncated] : {std::pair{whole, false}, {cut, true}}) {
    SCOPED_TRACE(file.string());
    media::AvOptions o;
    o.audio = false;
    auto r = media::AvReader::open(file.string(), o);
    ASSERT_TRUE(r) << r.status().message();
    VideoFrame f;
    Timestamp vts = 0, ats = 0;
    std::vector<float> audio;
    std::int64_t first = 0;
    int frames = 0;
    for (;;) {
      auto k = (*r)->next(f, vts, audio, first, ats);
      if (!k || *k == media::AvReader::Kind::kEnd) break;
      frames += *k == media::AvReader::Kind::kVideo;
    }
    const std::string note = (*r)->truncation_note();
    EXPECT_GT(frames, 0);
    if (truncated) {
      EXPECT_NE(note.find(file.string()), std::string::npos) << note;
      EXPECT_NE(note.find("truncated"), std::string::npos) << note;
    } else {
      EXPECT_EQ(note, "");
    }
  }
  fs::remove_all(dir);
}

// A WAV cut short: the samples that are there, and a note naming the file (a whole file has none).
TEST(BadMedia, AWavCutShortIsNamed) {
  const fs::path whole = test::fixture("media/crema1001_hap_stereo44k.wav");
  const fs::path cut = fs::temp_directory_path() / ("moodflow_cut_" + std::to_string(::getpid()) + ".wav");
  {
    std::ifstream in(whole, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  }
  auto w = media::AudioReader::open(whole.string());
  ASSERT_TRUE(w) << w.status().message();
  EXPECT_EQ((*w)->truncation_note(), "");
  auto c = media::AudioReader::open(cut.string());
  ASSERT_TRUE(c) << c.status().message();
  EXPECT_NE((*c)->truncation_note().find(cut.string()), std::string::npos) << (*c)->truncation_note();
  EXPECT_NEAR(static_cast<double>((*c)->frames()), static_cast<double>((*w)->frames()) / 2, 0.01 * static_cast<double>((*w)->frames()));
  fs::remove(cut);
}

// A recording's timeline is checked row by row: sizes, increasing times per stream, and that audio.wav holds what
// it lists; each error names timeline.csv and the line.
TEST(Recording, TimelineRowsAreChecked) {
  const fs::path dir = fs::temp_directory_path() / ("moodflow_timeline_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  {
    auto w = media::WavWriter::open((dir / "audio.wav").string(), 16000, 1, true);
    ASSERT_TRUE(w);
    std::vector<float> s(3200, 0.0f);
    ASSERT_TRUE((*w)->write(s.data(), 3200).is_ok());
    ASSERT_TRUE((*w)->close().is_ok());
  }
  const std::string header = "stream,index,timestamp_us,capture_ns,frames\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"audio,0,0,0,-5\n", "timeline.csv:2"},
      {"audio,0,0,0,1600\naudio,1,0,0,1600\n", "timeline.csv:3"},
      {"audio,0,0,0,1600\naudio,1,100000,0,1600\naudio,2,200000,0,1600\n", "holds 3200"},
      {"audio,0,0,0,300000000\n", "timeline.csv:2"},
  };
  for (const auto& [rows, want] : cases) {
    SCOPED_TRACE(rows);
    std::ofstream(dir / "timeline.csv") << header << rows;
    auto h = NodeHarness::create("recording", "dir = \"" + dir.string() + "\"");
    ASSERT_TRUE(h) << h.status().message();
    Status st = (*h)->open();
    if (st.is_ok()) st = drain(**h);
    ASSERT_FALSE(st.is_ok() || st.is_end_of_stream()) << "no error";
    EXPECT_NE(st.message().find(want), std::string::npos) << st.message();
  }
  // And a good one replays.
  std::ofstream(dir / "timeline.csv") << header << "audio,0,0,0,1600\naudio,1,100000,0,1600\n";
  auto h = source("recording", "dir = \"" + dir.string() + "\"");
  ASSERT_TRUE(h);
  EXPECT_TRUE(drain(*h).is_end_of_stream());
  EXPECT_EQ(h->output("audio").size(), 2u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace moodflow
