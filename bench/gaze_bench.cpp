// The per-frame cost of the eyes and the geometric channels, beside the landmark tracker's, on real clips:
//
//   bench_gaze OUT.md CLIP...
//
// Decodes each clip (OpenCV), tracks it (LandmarkDetector, face_tracker's defaults but the verify search inline), and on every tracked frame times
// (steady clock, one thread) the two pupils (PupilLocator::locate, both eyes) and the geometric channels
// (measure_face + GeometricChannels::update), each 5 times in a row, keeping the fastest of the five (the cost without
// the machine's interruptions) and the first (the cost in the stream, caches as the tracker left them). Writes the
// table (p50 / p99 / max per frame, µs) to OUT.md and prints it.
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "retarget/model/face_geometry.hpp"
#include "tracking/model/gaze.hpp"
#include "tracking/model/landmark_detector.hpp"

using namespace moodflow;

namespace {

double now_us() {
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double pct(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: bench_gaze OUT.md CLIP...\n");
    return 2;
  }
  if (std::getenv("BENCH_CV_THREADS")) cv::setNumThreads(std::atoi(std::getenv("BENCH_CV_THREADS")));
  std::vector<double> track_first, gaze_first, gaze_best, geo_first, geo_best;
  std::string sizes;
  int frames = 0;
  for (int a = 2; a < argc; ++a) {
    cv::VideoCapture cap(argv[a]);
    if (!cap.isOpened()) {
      std::fprintf(stderr, "%s: cannot open\n", argv[a]);
      return 1;
    }
    face::DetectorOptions o;
    o.verify_in_background = false;  // one thread: no verify search running beside the timed code
    auto det = face::LandmarkDetector::create(o);
    if (!det) {
      std::fprintf(stderr, "%s\n", det.status().message().c_str());
      return 1;
    }
    face::PupilLocator pupils;
    retarget::GeometricChannels geo;
    std::vector<float> out;
    cv::Mat frame, gray;
    double t = 0;
    while (cap.read(frame)) {
      cv::cvtColor(frame, gray, cv::COLOR_BGR2GRAY);
      if (sizes.find(fmt::format("{}x{}", gray.cols, gray.rows)) == std::string::npos) {
        sizes += fmt::format("{}{}x{}", sizes.empty() ? "" : ", ", gray.cols, gray.rows);
      }
      const double t0 = now_us();
      const face::LandmarkResult r = (*det)->process(gray);
      track_first.push_back(now_us() - t0);
      t += 1.0 / 30;
      if (!r.found) continue;
      ++frames;
      std::array<float, 4> p{};
      for (int rep = 0; rep < 5; ++rep) {
        const double g0 = now_us();
        const face::Pupil left = pupils.locate(gray, face::eye_contour(r.points.data(), face::Eye::kLeft));
        const face::Pupil right = pupils.locate(gray, face::eye_contour(r.points.data(), face::Eye::kRight));
        const double g = now_us() - g0;
        const float none = std::numeric_limits<float>::quiet_NaN();
        p = {left.found ? left.x : none, left.y, right.found ? right.x : none, right.y};
        const double c0 = now_us();
        geo.update(t, retarget::measure_face(r.points.data(), p), 0, 0, 0, out);
        const double c = now_us() - c0;
        if (rep == 0) {
          gaze_first.push_back(g);
          geo_first.push_back(c);
          gaze_best.push_back(g);
          geo_best.push_back(c);
        } else {
          gaze_best.back() = std::min(gaze_best.back(), g);
          geo_best.back() = std::min(geo_best.back(), c);
        }
      }
    }
  }
  auto row = [](const char* what, const std::vector<double>& v) {
    return fmt::format("| {} | {:.0f} | {:.0f} | {:.0f} |\n", what, pct(v, 0.5), pct(v, 0.99), pct(v, 1.0));
  };
  std::string md = fmt::format("{} tracked frames of {} clip(s) ({}), one thread.\n\n", frames, argc - 2, sizes);
  md += "| per frame (µs) | p50 | p99 | max |\n| --- | --- | --- | --- |\n";
  md += row("landmarks (the tracker, for scale)", track_first);
  md += row("both pupils, in the stream", gaze_first);
  md += row("both pupils, fastest of 5", gaze_best);
  md += row("geometric channels, in the stream", geo_first);
  md += row("geometric channels, fastest of 5", geo_best);
  std::vector<double> sum(gaze_first.size());
  for (std::size_t i = 0; i < sum.size(); ++i) sum[i] = gaze_first[i] + geo_first[i];
  md += row("pupils + channels, in the stream", sum);
  std::ofstream(argv[1]) << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
