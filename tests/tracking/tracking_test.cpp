// The landmark tracker against an independent reference: face-api's 68-point CNN (a different model from
// dlib's regression trees) on every frame of CREMA-D actor 1001 and MEAD M030. Error per frame: mean
// point-to-point distance over the 68 points, normalised by the reference's outer-eye-corner distance
// (points 36 and 45). Also: the CSV readers, and loss/re-acquisition on a clip with the face masked out.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <tuple>
#include <fstream>

#include "common/data.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "common/frame_mat.hpp"
#include "tracking/model/landmark_csv.hpp"
#include "tracking/model/performer.hpp"
#include <opencv2/imgproc.hpp>

namespace moodflow {
namespace {

namespace fs = std::filesystem;
using testing::NodeHarness;

std::vector<Packet> decode(const fs::path& video) {
  auto h = NodeHarness::create("video_file", "path = \"" + video.string() + "\"");
  EXPECT_TRUE(h);
  EXPECT_TRUE((*h)->open().is_ok());
  for (;;) {
    Status st = (*h)->run();
    if (!st.is_ok()) break;
  }
  return (*h)->output("frames");
}

std::vector<Packet> track(const std::vector<Packet>& frames, const std::string& params = "") {
  auto h = NodeHarness::create("face_tracker", params);
  EXPECT_TRUE(h) << h.status().message();
  Status st = (*h)->open();
  EXPECT_TRUE(st.is_ok()) << st.to_string();
  for (const auto& f : frames) {
    (*h)->push("frames", f);
    EXPECT_TRUE((*h)->run().is_ok());
  }
  return (*h)->output("face");
}

struct ClipScore {
  double mean_error = 0;  // normalised by the outer-eye distance
  double coverage = 0;    // fraction of reference frames where we have landmarks
  int frames = 0;
};

ClipScore score(const std::vector<Packet>& faces, const face::LandmarkFile& ref) {
  ClipScore s;
  int have = 0, both = 0;
  double sum = 0;
  for (const auto& r : ref.rows) {
    if (!r.success) continue;
    s.frames++;
    if (r.frame >= static_cast<std::int64_t>(faces.size())) continue;
    const auto& o = faces[static_cast<std::size_t>(r.frame)].get<FaceObservation>();
    if (!o.success) continue;
    have++;
    const double iod = std::hypot(r.points[2 * 36] - r.points[2 * 45], r.points[2 * 36 + 1] - r.points[2 * 45 + 1]);
    double e = 0;
    for (int i = 0; i < 68; ++i) e += std::hypot(o.landmarks[2 * i] - r.points[2 * i], o.landmarks[2 * i + 1] - r.points[2 * i + 1]);
    sum += e / 68.0 / iod;
    if (std::getenv("MOODFLOW_TRACKER_DEBUG")) std::fprintf(stderr, "frame %lld err %.3f det %d\n", static_cast<long long>(r.frame), e / 68.0 / iod, o.detected ? 1 : 0);
    both++;
  }
  s.mean_error = both ? sum / both : 1.0;
  s.coverage = s.frames ? static_cast<double>(have) / s.frames : 0.0;
  return s;
}

// Calls f(clip path, its decoded frames, its reference landmarks) for every clip of `ext` in `video_dir` (under
// ../shared/data); a clip without its reference CSV in `ref_dir` is a failure.
template <class F>
void for_each_clip(const std::string& video_dir, const std::string& ref_dir, const std::string& ext, F&& f) {
  const fs::path vd = test::shared_data_dir() / video_dir, rd = test::shared_data_dir() / ref_dir;
  for (const auto& e : fs::directory_iterator(vd)) {
    if (e.path().extension() != ext) continue;
    const fs::path ref = rd / (e.path().stem().string() + ".csv");
    if (!fs::exists(ref)) {
      ADD_FAILURE() << e.path() << ": no reference landmarks " << ref;
      continue;
    }
    auto r = face::read_landmark_csv(ref.string());
    ASSERT_TRUE(r) << r.status().message();
    f(e.path(), decode(e.path()), *r);
  }
}

// Checks every clip: coverage >= 99% always; mean error <= `per_clip` for every clip, and the median clip
// <= 5%.
void check_clips(const std::string& video_dir, const std::string& ref_dir, const std::string& ext, double per_clip,
                 const std::string& params = std::getenv("MOODFLOW_TRACKER_PARAMS") ? std::getenv("MOODFLOW_TRACKER_PARAMS")
                                                                                      : "filter = false") {
  std::vector<double> errors;
  int clips = 0;
  for_each_clip(video_dir, ref_dir, ext, [&](const fs::path& clip, const auto& frames, const auto& ref) {
    const auto faces = track(frames, params);
    ASSERT_EQ(faces.size(), frames.size());
    const ClipScore s = score(faces, ref);
    std::printf("landmarks vs face-api: %-40s %3d frames, mean error %.2f%% of the eye distance, coverage %.1f%%\n",
                clip.filename().c_str(), s.frames, 100 * s.mean_error, 100 * s.coverage);
    EXPECT_LE(s.mean_error, per_clip) << clip;
    EXPECT_GE(s.coverage, 0.99) << clip;
    errors.push_back(s.mean_error);
    clips++;
  });
  ASSERT_GT(clips, 0);
  std::printf("%d clips checked\n", clips);
  std::sort(errors.begin(), errors.end());
  EXPECT_LE(errors[errors.size() / 2], 0.05);
}

TEST(FaceTracker, CremaD1001AgainstFaceApiReference) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  check_clips("crema-d/actor1001/video", "crema-d/actor1001/landmarks_faceapi68", ".flv", 0.05);
}

// The live graphs cut the landmark cascade to 7 of its 15 levels (about half the predictor's time in live mode,
// bench/latency.sh): against the same independent reference, on the 6 CREMA-D clips and (from ../shared/data when
// there) the 8 MEAD clips, that keeps every clip within its set's bound (5%; MEAD 15%, as
// MeadM030AgainstFaceApiReference) and the mean error over all the clips within 0.3 points of the full cascade's.
TEST(FaceTracker, SevenCascadeLevelsKeepTheAccuracy) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  struct Set {
    const char *video, *ref, *ext;
    double per_clip;
  };
  double full = 0, cut = 0;
  int clips = 0;
  for (const Set& set : {Set{"crema-d/actor1001/video", "crema-d/actor1001/landmarks_faceapi68", ".flv", 0.05},
                         Set{"mead/M030/video", "mead/M030/landmarks_faceapi68", ".mp4", 0.15}}) {
    if (!fs::exists(test::shared_data_dir() / set.video)) {
      std::printf("../shared/data/%s not here: not checked\n", set.video);
      continue;
    }
    for_each_clip(set.video, set.ref, set.ext, [&](const fs::path& clip, const auto& frames, const auto& ref) {
      const double a = score(track(frames, "filter = false"), ref).mean_error;
      const double b = score(track(frames, "filter = false\ncascade_levels = 7"), ref).mean_error;
      std::printf("%-40s 15 levels %.2f%%, 7 levels %.2f%%\n", clip.filename().c_str(), 100 * a, 100 * b);
      EXPECT_LE(b, set.per_clip) << clip;
      full += a;
      cut += b;
      ++clips;
    });
  }
  ASSERT_GT(clips, 0);
  std::printf("mean over %d clips: 15 levels %.2f%%, 7 levels %.2f%%\n", clips, 100 * full / clips, 100 * cut / clips);
  EXPECT_LE(cut / clips, full / clips + 0.003);
}

TEST(FaceTracker, MeadM030AgainstFaceApiReference) {
  MOODFLOW_SHARED_DATA(dir, "mead/M030/video");
  // Three MEAD clips (disgusted, sad, angry) are at 5-13%: on their frames the reference itself is
  // visibly off the face (drawn over the frame, face-api's points sit some 15 px left of the mouth and
  // eyes while dlib's are on them), so they are held to 15% and reported; the rest meet 5%.
  check_clips("mead/M030/video", "mead/M030/landmarks_faceapi68", ".mp4", 0.15);
}

// Frames [from, to) made uniform gray: no face there.
void blank_frames(std::vector<Packet>& frames, std::size_t from, std::size_t to) {
  for (std::size_t i = from; i < to; ++i) {
    VideoFrame blank = frames[i].get<VideoFrame>();
    std::fill(blank.pixels.begin(), blank.pixels.end(), 128);
    frames[i] = Packet::make<VideoFrame>(frames[i].timestamp(), std::move(blank));
  }
}

TEST(FaceTracker, LosesAMaskedFaceAndReacquiresItWithinAFrame) {
  // A real clip (the shipped CREMA-D fixture) with frames 10..19 blanked: no face there, and the face is
  // back on frame 20. The stream never stops: one observation per frame.
  auto frames = decode(test::fixture("media/crema1001_neu.mp4"));
  ASSERT_GE(frames.size(), 30u);
  blank_frames(frames, 10, 20);
  const auto faces = track(frames);
  ASSERT_EQ(faces.size(), frames.size());
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const auto& o = faces[i].get<FaceObservation>();
    EXPECT_EQ(faces[i].timestamp(), frames[i].timestamp());
    if (i >= 10 && i < 20) {
      EXPECT_FALSE(o.success) << "frame " << i;
    } else {
      EXPECT_TRUE(o.success) << "frame " << i;
    }
  }
  EXPECT_TRUE(faces[20].get<FaceObservation>().detected);  // found again by the detector at once
}

// The eye aspect ratio of eye `first` (36: the subject's right, 42: left) in an observation: the lids' distance over
// the corners'.
double eye_ratio(const FaceObservation& o, int first) {
  auto pt = [&](int i) { return cv::Point2d(o.landmarks[static_cast<std::size_t>(2 * i)], o.landmarks[static_cast<std::size_t>(2 * i + 1)]); };
  const double w = cv::norm(pt(first) - pt(first + 3));
  return (cv::norm(pt(first + 1) - pt(first + 5)) + cv::norm(pt(first + 2) - pt(first + 4))) / (2 * w);
}

// How far each eye closes at frame `at` of a tracked clip, as a share of its median opening over the clip.
std::array<double, 2> closing_at(const std::vector<Packet>& faces, std::size_t at) {
  std::array<double, 2> c{};
  for (int e = 0; e < 2; ++e) {
    std::vector<double> r;
    for (const auto& p : faces) {
      if (p.get<FaceObservation>().success) r.push_back(eye_ratio(p.get<FaceObservation>(), e == 0 ? 36 : 42));
    }
    std::nth_element(r.begin(), r.begin() + static_cast<std::ptrdiff_t>(r.size() / 2), r.end());
    const double rest = r[r.size() / 2];
    c[static_cast<std::size_t>(e)] = 1 - eye_ratio(faces[at].get<FaceObservation>(), e == 0 ? 36 : 42) / rest;
  }
  return c;
}

// A blink of one frame (MEAD M030 angry, frame 92 at 25 fps: both eyes shut in the image, MediaPipe's lid ratio
// closes 0.79 and 0.53) must reach the tracker's output: the lids' and lips' own filter opens within the frame and passes at
// least 3/4 of the raw lids' closing. The landmarks' filter (fast_lids_lips = false, 3 Hz at rest) passes under half of
// it, so the check can fail.
TEST(FaceTracker, AOneFrameBlinkReachesTheLandmarks) {
  const fs::path clip = test::shared_data_dir() / "mead/M030/video/M030_front_angry_level3_001.mp4";
  if (!fs::exists(clip)) GTEST_SKIP() << "../shared/data/mead not here: not checked";
  const auto frames = decode(clip);
  ASSERT_GT(frames.size(), 95u);
  const auto raw = closing_at(track(frames, "filter = false"), 92);
  const auto lids = closing_at(track(frames), 92);
  const auto smoothed = closing_at(track(frames, "fast_lids_lips = false"), 92);
  for (int e = 0; e < 2; ++e) {
    const auto i = static_cast<std::size_t>(e);
    std::printf("eye %d at frame 92: closing %.2f raw, %.2f in the lids and lips filter, %.2f in the landmarks' filter\n", e,
                raw[i], lids[i], smoothed[i]);
    EXPECT_GT(raw[i], 0.4) << "eye " << e;  // the raw lids do close there
    EXPECT_GE(lids[i], 0.75 * raw[i]) << "eye " << e;
    EXPECT_LT(smoothed[i], 0.5 * raw[i]) << "eye " << e;
  }
}

// The clip nodding: each frame shifted up and down by 16 px at 2 Hz (whole pixels: no resampling), black above or
// below.
std::vector<Packet> nodding(const std::vector<Packet>& frames) {
  std::vector<Packet> out;
  for (const auto& p : frames) {
    const cv::Mat src = as_mat(p.get<VideoFrame>());
    const double t = ts::to_seconds(p.timestamp());
    const int dy = static_cast<int>(std::lround(16 * std::sin(2 * std::numbers::pi * 2 * t)));
    cv::Mat moved(src.size(), src.type(), cv::Scalar::all(0));
    const int from = std::max(0, -dy), to = std::max(0, dy), rows = src.rows - std::abs(dy);
    src.rowRange(from, from + rows).copyTo(moved.rowRange(to, to + rows));
    VideoFrame vf = p.get<VideoFrame>();
    assign(vf, moved, vf.format);
    out.push_back(Packet::make<VideoFrame>(p.timestamp(), std::move(vf)));
  }
  return out;
}

// The lids' frame-to-frame jitter: the mean change of each eye's opening from frame to frame, over its median.
double lid_jitter(const std::vector<Packet>& faces) {
  double sum = 0;
  int n = 0;
  for (const int first : {36, 42}) {
    std::vector<double> r;
    for (const auto& p : faces) {
      if (p.get<FaceObservation>().success) r.push_back(eye_ratio(p.get<FaceObservation>(), first));
    }
    if (r.size() < 2) continue;
    std::vector<double> sorted = r;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const double median = sorted[sorted.size() / 2];
    for (std::size_t i = 1; i < r.size(); ++i, ++n) sum += std::fabs(r[i] - r[i - 1]) / median;
  }
  return n > 0 ? sum / n : 0;
}

// The lids' and lips' filter opens with their motion on the face, not the head's: the shipped CREMA-D takes, nodding
// fast (16 px at 2 Hz, about 4 eye distances per second at the peaks), must not jitter more than the same takes held
// still (at most 10% more). Filtered in the image, the nod opened its cutoff and passed the lids' jitter: 19% more.
TEST(FaceTracker, ANodDoesNotOpenTheLidsFilter) {
  double still = 0, nod = 0;
  for (const char* take : {"neu", "hap", "ang"}) {
    const auto frames = decode(test::fixture(std::string("performer/crema1001_") + take + ".mp4"));
    ASSERT_GT(frames.size(), 50u);
    const double s = lid_jitter(track(frames)), m = lid_jitter(track(nodding(frames)));
    std::printf("%s: lid jitter %.4f held still, %.4f nodding\n", take, s, m);
    still += s;
    nod += m;
  }
  EXPECT_GT(still, 0);
  EXPECT_LE(nod, 1.1 * still);
}

// The live default: the verify search in the background with no frame waiting for it (`verify = "async"`). Replayed
// back to back, every search is still running when the next frames arrive, which is harder than live: the accuracy
// against the independent reference must still hold on every CREMA-D clip (searching on every frame), and a masked
// face must still be lost and found again within a frame.
TEST(FaceTracker, AsyncVerifyKeepsTheAccuracyAndTheReacquisition) {
  auto frames = decode(test::fixture("media/crema1001_neu.mp4"));
  ASSERT_GE(frames.size(), 30u);
  blank_frames(frames, 10, 20);
  const auto faces = track(frames, "verify = \"async\"\nverify_every = 1");
  ASSERT_EQ(faces.size(), frames.size());
  for (std::size_t i = 0; i < faces.size(); ++i) {
    EXPECT_EQ(faces[i].get<FaceObservation>().success, i < 10 || i >= 20) << "frame " << i;
  }
  if (!fs::exists(test::shared_data_dir() / "crema-d/actor1001/video")) {
    std::printf("../shared/data/crema-d not here: the accuracy is not checked\n");
    return;
  }
  check_clips("crema-d/actor1001/video", "crema-d/actor1001/landmarks_faceapi68", ".flv", 0.05,
              "filter = false\nverify = \"async\"\nverify_every = 1");
}

// Two faces in the frame: the tracker keeps the one it was following, and when it has to detect again (the frame
// went blank for a moment) it picks the face nearest the last track, on whichever side that was.
TEST(FaceTracker, WithTwoFacesPicksTheOneNearestTheLastTrack) {
  const auto clip = decode(test::fixture("media/crema1001_neu.mp4"));
  ASSERT_GE(clip.size(), 30u);
  for (const bool start_left : {true, false}) {
    std::vector<Packet> frames;
    for (std::size_t i = 0; i < 30; ++i) {
      const cv::Mat src = as_mat(clip[i].get<VideoFrame>());
      cv::Mat canvas(400, 1000, CV_8UC3, cv::Scalar(100, 100, 100));
      cv::Mat flipped;
      cv::flip(src, flipped, 1);  // the second face: the same person mirrored
      const bool both = i >= 10 && i != 20;
      if (i != 20) {
        if (start_left || both) src.copyTo(canvas(cv::Rect(0, 20, src.cols, src.rows)));
        if (!start_left || both) flipped.copyTo(canvas(cv::Rect(510, 20, src.cols, src.rows)));
      }
      VideoFrame vf;
      assign(vf, canvas, PixelFormat::kBgr8);
      vf.index = static_cast<std::int64_t>(i);
      frames.push_back(Packet::make<VideoFrame>(clip[i].timestamp(), std::move(vf)));
    }
    const auto faces = track(frames, "filter = false");
    ASSERT_EQ(faces.size(), frames.size());
    for (std::size_t i = 0; i < faces.size(); ++i) {
      const auto& o = faces[i].get<FaceObservation>();
      if (i == 20) {
        EXPECT_FALSE(o.success) << "blank frame";
        continue;
      }
      ASSERT_TRUE(o.success) << "frame " << i;
      const float cx = o.box[0] + o.box[2] / 2;
      EXPECT_EQ(cx < 500, start_left) << "frame " << i << " box centre x " << cx;
    }
    EXPECT_TRUE(faces[21].get<FaceObservation>().detected);
  }
}

TEST(FaceTracker, MissingModelIsAClearError) {
  auto h = NodeHarness::create("face_tracker", "model = \"/nonexistent/sp.dat\"");
  ASSERT_TRUE(h);
  EXPECT_EQ((*h)->open().message(), "/nonexistent/sp.dat: no such landmark model (Debian package libdlib-data installs it)");
}

TEST(LandmarkCsv, ReadsOpenFaceAndFaceApiAndRejectsNonFiniteValues) {
  const fs::path dir = fs::temp_directory_path() / "moodflow_csv_test";
  fs::create_directories(dir);
  std::string h = "frame, face_id, timestamp, confidence, success";
  for (int i = 0; i < 68; ++i) h += ", x_" + std::to_string(i);
  for (int i = 0; i < 68; ++i) h += ", y_" + std::to_string(i);
  auto row = [](int frame, double t, const std::string& bad) {
    std::string r = std::to_string(frame) + ", 0, " + std::to_string(t) + ", 0.98, 1";
    for (int i = 0; i < 68; ++i) r += ", " + (i == 5 && !bad.empty() ? bad : std::to_string(100 + i));
    for (int i = 0; i < 68; ++i) r += ", " + std::to_string(200 + i);
    return r;
  };
  std::ofstream(dir / "of.csv") << h << "\n" << row(1, 0.0, "") << "\n" << row(2, 0.04, "") << "\n";
  auto f = face::read_landmark_csv((dir / "of.csv").string());
  ASSERT_TRUE(f) << f.status().message();
  EXPECT_EQ(f->format, face::LandmarkFormat::kOpenFace);
  ASSERT_EQ(f->rows.size(), 2u);
  EXPECT_DOUBLE_EQ(f->rows[1].timestamp_s, 0.04);
  EXPECT_FLOAT_EQ(f->rows[1].points[2 * 67], 167.0f);
  EXPECT_FLOAT_EQ(f->rows[1].points[2 * 67 + 1], 267.0f);
  std::ofstream(dir / "nan.csv") << h << "\n" << row(1, 0.0, "") << "\n" << row(2, 0.04, "nan") << "\n";
  auto bad = face::read_landmark_csv((dir / "nan.csv").string());
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.status().message(), (dir / "nan.csv").string() + ":3: non-finite landmark 5 (x_5 = nan)");
  // Timestamps: from 0, increasing, in range; frame numbers in range. Each an error naming file:line.
  for (const auto& [name, rows, want] : std::vector<std::tuple<std::string, std::string, std::string>>{
           {"repeat.csv", row(1, 0.0, "") + "\n" + row(2, 0.0, "") + "\n", ":3: timestamp"},
           {"negative.csv", row(1, -0.5, "") + "\n", ":2: timestamp"},
           {"huge.csv", row(1, 1e300, "") + "\n", ":2: timestamp"},
           {"frame.csv", "1e300, 0, 0.0, 0.98, 1" + row(1, 0.0, "").substr(row(1, 0.0, "").find(", 0.98, 1") + 9) + "\n", ":2: frame number"}}) {
    std::ofstream(dir / name) << h << "\n" << rows;
    auto r = face::read_landmark_csv((dir / name).string());
    ASSERT_FALSE(r) << name;
    EXPECT_NE(r.status().message().find((dir / name).string() + want), std::string::npos) << r.status().message();
  }
  MOODFLOW_SHARED_DATA(ref, "crema-d/actor1001/landmarks_faceapi68/1001_DFA_NEU_XX.csv");
  auto fa = face::read_landmark_csv(ref.string());
  ASSERT_TRUE(fa) << fa.status().message();
  EXPECT_EQ(fa->format, face::LandmarkFormat::kFaceApi);
  EXPECT_EQ(fa->rows.size(), 61u);
}

}  // namespace
}  // namespace moodflow

namespace moodflow {
namespace {

// Head pose from the tracked landmarks against MEAD's per-frame pose from a 3-D face reconstruction (an
// independent estimate): the angles move together.
TEST(FaceTracker, HeadPoseFollowsAnIndependent3dmmEstimate) {
  MOODFLOW_SHARED_DATA(dir, "mead/M030/video");
  std::vector<std::array<double, 3>> a, b;
  for (const auto& e : fs::directory_iterator(dir)) {
    const fs::path ref = test::shared_data_dir() / "mead/M030/headpose_3dmm" / (e.path().stem().string() + ".csv");
    if (e.path().extension() != ".mp4" || !fs::exists(ref)) continue;
    const auto faces = track(decode(e.path()));
    std::ifstream f(ref);
    std::string line;
    std::getline(f, line);
    while (std::getline(f, line)) {
      long frame = 0;
      double t = 0, p = 0, y = 0, r = 0;
      if (std::sscanf(line.c_str(), "%ld,%lf,%lf,%lf,%lf", &frame, &t, &p, &y, &r) != 5) continue;
      if (frame < 0 || frame >= static_cast<long>(faces.size())) continue;
      const auto& o = faces[static_cast<std::size_t>(frame)].get<FaceObservation>();
      if (!o.pose.valid) continue;
      a.push_back({o.pose.pitch_deg, o.pose.yaw_deg, o.pose.roll_deg});
      b.push_back({p, y, r});
    }
  }
  ASSERT_GT(a.size(), 50u);
  for (int k = 0; k < 3; ++k) {
    double ma = 0, mb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      ma += a[i][k];
      mb += b[i][k];
    }
    ma /= a.size();
    mb /= b.size();
    double sab = 0, saa = 0, sbb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      sab += (a[i][k] - ma) * (b[i][k] - mb);
      saa += (a[i][k] - ma) * (a[i][k] - ma);
      sbb += (b[i][k] - mb) * (b[i][k] - mb);
    }
    const double corr = sab / std::sqrt(saa * sbb);
    std::printf("head pose vs 3DMM, %s: r = %.2f\n", k == 0 ? "pitch" : k == 1 ? "yaw" : "roll", corr);
    EXPECT_GT(corr, 0.6) << "angle " << k;
  }
}


// ------------------------------------------------------------------------------------ performer model (§3.1)

face::Points2 points_of(const FaceObservation& o) {
  face::Points2 p(kLandmarks, 2);
  for (int i = 0; i < kLandmarks; ++i) {
    p(i, 0) = o.landmarks[static_cast<std::size_t>(2 * i)];
    p(i, 1) = o.landmarks[static_cast<std::size_t>(2 * i + 1)];
  }
  return p;
}

// Trains a performer bundle on the tracked frames of `frames` (as `moodflow train` will) into `dir`.
face::PerformerModel train_bundle(const std::vector<Packet>& frames, const fs::path& dir, const std::string& clip) {
  const auto faces = track(frames, "filter = false");
  face::PerformerTrainer t;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const auto& o = faces[i].get<FaceObservation>();
    if (!o.success) continue;
    EXPECT_TRUE(t.add(clip, as_mat(frames[i].get<VideoFrame>()), points_of(o)).is_ok());
  }
  auto m = t.fit();
  EXPECT_TRUE(m) << m.status().message();
  fs::remove_all(dir);
  EXPECT_TRUE(m->save(dir.string()).is_ok());
  return std::move(*m);
}

TEST(FaceTracker, WithAPerformerBundleEmitsTheFacialConfiguration) {
  const auto frames = decode(test::fixture("media/crema1001_neu.mp4"));
  const fs::path dir = fs::temp_directory_path() / ("moodflow_bundle_" + std::to_string(::getpid()));
  const face::PerformerModel m = train_bundle(frames, dir, "crema1001_neu");
  auto h = NodeHarness::create("face_tracker", "filter = false\nperformer = \"" + dir.string() + "\"");
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  for (const auto& f : frames) {
    (*h)->push("frames", f);
    ASSERT_TRUE((*h)->run().is_ok());
  }
  const auto faces = (*h)->output("face");
  const auto patches = (*h)->output("patch");
  ASSERT_EQ(faces.size(), frames.size());
  ASSERT_EQ(patches.size(), frames.size());
  face::PerformerModel::Workspace ws;
  face::FaceConfiguration c;
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const auto& o = faces[i].get<FaceObservation>();
    ASSERT_TRUE(o.success);
    ASSERT_EQ(static_cast<int>(o.b_s.size()), m.shape_components());
    ASSERT_EQ(static_cast<int>(o.b_g.size()), m.texture_components());
    ASSERT_EQ(static_cast<int>(o.y.size()), m.y_dims());
    // The node's y is the library's configuration of the same frame and landmarks (float precision).
    ASSERT_TRUE(m.configure(as_mat(frames[i].get<VideoFrame>()), points_of(o), ws, c).is_ok());
    for (int k = 0; k < m.y_dims(); ++k) EXPECT_NEAR(o.y[static_cast<std::size_t>(k)], c.y[k], 1e-3 * (1 + std::abs(c.y[k])));
    const auto& p = patches[i].get<VideoFrame>();
    EXPECT_EQ(p.width, m.warp().width());
    EXPECT_EQ(p.format, PixelFormat::kGray8);
    EXPECT_EQ(patches[i].timestamp(), frames[i].timestamp());
  }
  // A bundle that does not load is an error at open, naming the file.
  fs::resize_file(dir / "face_shape.pca", 100);
  auto bad = NodeHarness::create("face_tracker", "performer = \"" + dir.string() + "\"");
  ASSERT_TRUE(bad);
  const Status st = (*bad)->open();
  EXPECT_FALSE(st.is_ok());
  EXPECT_NE(st.message().find("face_shape.pca"), std::string::npos) << st.message();
  fs::remove_all(dir);
}

// A bundle from another performer (issue #8): the performer's texture model leaves most of somebody else's
// shape-normalised texture unexplained. Trained on the neutral take only: the performer's other takes (unseen
// expressions) must pass with y, other people's faces (a GRID speaker shipped in tests/fixtures/grid; more GRID
// speakers and MEAD M030 from ../shared/data when there) must be flagged on every frame with y withheld, and
// mismatch = "error" must stop at the first frame, naming it.
TEST(FaceTracker, FlagsAFaceThatIsNotThePerformers) {
  const fs::path dir = fs::temp_directory_path() / ("moodflow_bundle_mm_" + std::to_string(::getpid()));
  train_bundle(decode(test::fixture("media/crema1001_neu.mp4")), dir, "crema1001_neu");
  const std::string params = "performer = \"" + dir.string() + "\"";
  auto run_clip = [&](const fs::path& video, int& flagged, int& tracked, float& worst, float& best) {
    flagged = tracked = 0;
    worst = 0, best = 1e9f;
    for (const auto& p : track(decode(video), params)) {
      const auto& o = p.get<FaceObservation>();
      if (!o.success) continue;
      ++tracked;
      flagged += o.not_performer;
      EXPECT_EQ(o.y.empty(), o.not_performer) << video << " frame " << o.frame_index;
      worst = std::max(worst, o.texture_residual), best = std::min(best, o.texture_residual);
    }
  };
  int flagged = 0, tracked = 0;
  float worst = 0, best = 0;
  for (const char* take : {"performer/crema1001_neu.mp4", "performer/crema1001_hap.mp4", "performer/crema1001_ang.mp4"}) {
    run_clip(test::fixture(take), flagged, tracked, worst, best);
    std::printf("the performer, %-28s %3d tracked, %3d flagged, texture residual %.3f-%.3f\n", take, tracked, flagged, best, worst);
    EXPECT_GT(tracked, 40) << take;
    EXPECT_EQ(flagged, 0) << take;
  }
  // Somebody else: the shipped GRID take (tests/fixtures/grid, so this half runs on a clone), and more speakers
  // and MEAD M030 from ../shared/data when it is there.
  std::vector<fs::path> others{test::fixture("grid/grid_bbaf2n.mp4")};
  for (const char* rel : {"grid/lbax4n.mpg", "grid/pwij3p.mpg", "grid/sbia1a.mpg", "mead/M030/video/M030_front_neutral_level1_001.mp4"}) {
    if (fs::exists(test::shared_data_dir() / rel)) {
      others.push_back(test::shared_data_dir() / rel);
    } else {
      std::printf("../shared/data/%s not here: that face not checked (the shipped GRID take is)\n", rel);
    }
  }
  for (const auto& v : others) {
    run_clip(v, flagged, tracked, worst, best);
    std::printf("somebody else, %-28s %3d tracked, %3d flagged, texture residual %.3f-%.3f\n", v.filename().c_str(), tracked, flagged, best, worst);
    EXPECT_GT(tracked, 40) << v;
    EXPECT_EQ(flagged, tracked) << v;
  }
  // mismatch = "error": the first frame of somebody else stops the node with a message naming the frame.
  {
    auto h = NodeHarness::create("face_tracker", params + "\nmismatch = \"error\"");
    ASSERT_TRUE(h);
    ASSERT_TRUE((*h)->open().is_ok());
    const auto frames = decode(others.front());
    ASSERT_FALSE(frames.empty()) << others.front();
    (*h)->push("frames", frames.front());
    const Status st = (*h)->run();
    EXPECT_FALSE(st.is_ok());
    EXPECT_NE(st.message().find("frame 0 (0.000 s): the face does not match the performer"), std::string::npos) << st.message();
  }
  fs::remove_all(dir);
}

// The synthetic check of issue #4: a real frame moved by known similarity transforms (cv::warpAffine, independent
// of the tracker); each copy is tracked from scratch. The aligned shape (b_s) must not move, the landmarks must
// follow the transform, the head pose's roll must turn by the rotation, its distance scale by 1 / scale, and its
// yaw and pitch change only by the change in the viewing ray.
TEST(FaceTracker, KnownSimilarityTransformsOfARealFaceAreRecovered) {
  const auto frames = decode(test::fixture("media/crema1001_neu.mp4"));
  const fs::path dir = fs::temp_directory_path() / ("moodflow_bundle_sim_" + std::to_string(::getpid()));
  const face::PerformerModel m = train_bundle(frames, dir, "crema1001_neu");
  const cv::Mat src = as_mat(frames[12].get<VideoFrame>());
  struct Move {
    double scale, angle_deg, dx, dy;
  };
  const std::vector<Move> moves = {{1.0, 0, 0, 0},     {1.0, 12, 30, -20}, {1.0, -18, -40, 10}, {0.75, 0, 60, 40},
                                   {1.35, 0, -30, -10}, {0.85, 22, 20, 30}, {1.2, -25, -50, 20}, {1.0, 0, 120, 70}};
  // The frame's face centre goes to the middle of a 640 × 480 canvas, then the move about that point.
  const cv::Point2f centre(240.0f, 180.0f);
  struct Seen {
    face::Points2 landmarks;
    Eigen::VectorXd b_s;
    HeadPose pose;
    cv::Mat a;
  };
  std::vector<Seen> seen;
  for (const Move& mv : moves) {
    cv::Mat a = cv::getRotationMatrix2D(centre, mv.angle_deg, mv.scale);
    a.at<double>(0, 2) += 80 + mv.dx;
    a.at<double>(1, 2) += 60 + mv.dy;
    cv::Mat out;
    cv::warpAffine(src, out, a, cv::Size(640, 480), cv::INTER_CUBIC, cv::BORDER_CONSTANT, cv::Scalar(90, 90, 90));
    VideoFrame vf;
    assign(vf, out, PixelFormat::kBgr8);
    // Full-resolution detection: the smallest copy's face is below the HOG window at the default half scale.
    auto h = NodeHarness::create("face_tracker",
                                 "filter = false\ndetect_scale = 1.0\nperformer = \"" + dir.string() + "\"");
    ASSERT_TRUE(h);
    ASSERT_TRUE((*h)->open().is_ok());
    (*h)->push("frames", Packet::make<VideoFrame>(0, std::move(vf)));
    ASSERT_TRUE((*h)->run().is_ok());
    const auto& o = (*h)->output("face").at(0).get<FaceObservation>();
    ASSERT_TRUE(o.success) << "scale " << mv.scale << " angle " << mv.angle_deg;
    seen.push_back({points_of(o), Eigen::Map<const Eigen::VectorXf>(o.b_s.data(), static_cast<Eigen::Index>(o.b_s.size())).cast<double>(), o.pose, a});
  }
  const Seen& ref = seen[0];
  const double iod = (ref.landmarks.row(45) - ref.landmarks.row(36)).norm();
  // The aligned shape's change, from b_s (orthonormal modes: |Δb_s| is the aligned shape's change within the
  // model), as RMS per point relative to the reference shape's outer-eye distance.
  const double ref_iod = (m.reference_shape().row(45) - m.reference_shape().row(36)).norm();
  for (std::size_t k = 1; k < moves.size(); ++k) {
    const Move& mv = moves[k];
    // Where the reference's landmarks go under this move relative to the reference placement.
    const cv::Mat& a0 = ref.a;
    const cv::Mat& a1 = seen[k].a;
    Eigen::Matrix3d A0 = Eigen::Matrix3d::Identity(), A1 = Eigen::Matrix3d::Identity();
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 3; ++c) {
        A0(r, c) = a0.at<double>(r, c);
        A1(r, c) = a1.at<double>(r, c);
      }
    const Eigen::Matrix3d rel = A1 * A0.inverse();
    double err = 0;
    for (int i = 0; i < kLandmarks; ++i) {
      const Eigen::Vector3d p(ref.landmarks(i, 0), ref.landmarks(i, 1), 1.0);
      const Eigen::Vector3d q = rel * p;
      err += std::hypot(q.x() - seen[k].landmarks(i, 0), q.y() - seen[k].landmarks(i, 1));
    }
    err /= kLandmarks * iod * mv.scale;
    const double dbs = (seen[k].b_s - ref.b_s).norm() / std::sqrt(double{kLandmarks}) / ref_iod;
    const double droll = seen[k].pose.roll_deg - ref.pose.roll_deg;
    const double ztz = seen[k].pose.tz * mv.scale / ref.pose.tz;
    std::printf("similarity scale %.2f angle %+5.1f: landmarks %.2f%% of eye distance from the moved reference, "
                "aligned shape moved %.2f%% of eye distance, roll %+6.2f deg (expected %+5.1f), tz x scale / tz0 %.3f\n",
                mv.scale, mv.angle_deg, 100 * err, 100 * dbs, droll, mv.angle_deg, ztz);
    EXPECT_LT(err, 0.03) << k;
    // Bounds set above the measured worst (deterministic: one frame, fixed moves), with the margin each leaves:
    // the aligned shape within 1.5% of the eye distance (measured worst 1.33%, scale 1.20 angle -25: margin 0.17
    // points);
    EXPECT_LT(dbs, 0.015) << k;
    // roll turns by the rotation within 0.5° on the four rotated copies (measured worst 0.43°, angle -18: margin
    // 0.07°) and within 1.5° on every copy (measured worst +1.12° on the unrotated copy at scale 0.75, where the face
    // is smallest; -0.63° and +0.55° on two other unrotated ones: margin 0.38°);
    EXPECT_NEAR(droll, mv.angle_deg, 1.5) << k;
    if (mv.angle_deg != 0) {
      EXPECT_NEAR(droll, mv.angle_deg, 0.5) << k;
    }
    // the distance scales by 1 / scale within 0.5% (measured worst 0.3%: margin 0.2 points).
    EXPECT_NEAR(ztz, 1.0, 0.005) << k;
    // Moving a face across the image under a perspective camera is turning it relative to the optical axis: the
    // same image at another place is a head rotated by the change in the viewing ray's angle (f = frame width).
    auto ray = [](const face::Points2& p) -> Eigen::Vector2d {
      const Eigen::Vector2d c = p.colwise().mean().transpose();
      return Eigen::Vector2d(std::atan((c.x() - 319.5) / 640.0), std::atan((c.y() - 239.5) / 640.0)) * (180.0 / M_PI);
    };
    const Eigen::Vector2d dray = ray(seen[k].landmarks) - ray(ref.landmarks);
    // (Checked on the moves without rotation: with a rotation, the ray's turn and the roll compose as rotations,
    // and their Euler angles no longer simply add.)
    if (mv.angle_deg == 0) {
      EXPECT_NEAR(seen[k].pose.yaw_deg - ref.pose.yaw_deg, -dray.x(), 2.0) << k;
      EXPECT_NEAR(seen[k].pose.pitch_deg - ref.pose.pitch_deg, -dray.y(), 2.0) << k;
    }
  }
  fs::remove_all(dir);
}

}  // namespace
}  // namespace moodflow
