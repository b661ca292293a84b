// The landmark model as LandmarkDetector::create loads it (its own reader of dlib's serialisation, for speed) against
// dlib's reader, the reference: the predictor must serialise to the same bytes, whole and cut to the first levels of
// its cascade. And a cut-off model file is an error naming the file. Skips where Debian's libdlib-data is missing.
#include <gtest/gtest.h>

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tracking/model/landmark_detector.hpp"

namespace {

const std::string kModel = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";

// dlib's own reading of the model, in parts, once.
struct DlibParts {
  int version = 0;
  dlib::matrix<float, 0, 1> initial;
  std::vector<std::vector<dlib::impl::regression_tree>> forests;
  std::vector<std::vector<unsigned long>> anchors;
  std::vector<std::vector<dlib::vector<float, 2>>> deltas;
  double seconds = 0;
};

const DlibParts& dlib_parts() {
  static const DlibParts parts = [] {
    DlibParts p;
    const auto t0 = std::chrono::steady_clock::now();
    std::ifstream in(kModel, std::ios::binary);
    dlib::deserialize(p.version, in);
    dlib::deserialize(p.initial, in);
    dlib::deserialize(p.forests, in);
    dlib::deserialize(p.anchors, in);
    dlib::deserialize(p.deltas, in);
    p.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return p;
  }();
  return parts;
}

// The model cut to its first `levels` levels (0: all), as dlib's serialize(shape_predictor) writes it: version 1 and
// the four parts.
std::string dlib_bytes(int levels) {
  const DlibParts& p = dlib_parts();
  const std::size_t keep = levels > 0 ? static_cast<std::size_t>(levels) : p.forests.size();
  std::ostringstream out;
  dlib::serialize(p.version, out);
  dlib::serialize(p.initial, out);
  dlib::serialize(std::vector(p.forests.begin(), p.forests.begin() + static_cast<std::ptrdiff_t>(keep)), out);
  dlib::serialize(std::vector(p.anchors.begin(), p.anchors.begin() + static_cast<std::ptrdiff_t>(keep)), out);
  dlib::serialize(std::vector(p.deltas.begin(), p.deltas.begin() + static_cast<std::ptrdiff_t>(keep)), out);
  return out.str();
}

}  // namespace

TEST(LandmarkModel, LoadedAsDlibReadsItWholeAndCut) {
  if (!std::filesystem::exists(kModel)) GTEST_SKIP() << kModel << " not here (Debian package libdlib-data)";
  for (int levels : {0, 7}) {
    moodflow::face::DetectorOptions opt;
    opt.cascade_levels = levels;
    const auto t0 = std::chrono::steady_clock::now();
    auto det = moodflow::face::LandmarkDetector::create(opt);
    const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(det) << det.status().message();
    std::printf("levels %d: LandmarkDetector::create %.3f s (the model and the face detector); dlib's reader, the model alone: %.3f s\n",
                levels, took, dlib_parts().seconds);
    const std::string ours = (*det)->predictor_bytes();
    const std::string ref = dlib_bytes(levels);
    EXPECT_GT(ref.size(), 1000000u);
    EXPECT_TRUE(ours == ref) << "levels " << levels << ": " << ours.size() << " bytes against dlib's " << ref.size();
  }
}

TEST(LandmarkModel, TheFaceDetectorIsDlibsOwn) {
  if (!std::filesystem::exists(kModel)) GTEST_SKIP() << kModel << " not here (Debian package libdlib-data)";
  auto det = moodflow::face::LandmarkDetector::create({});
  ASSERT_TRUE(det) << det.status().message();
  std::ostringstream ref;
  dlib::serialize(dlib::get_frontal_face_detector(), ref);
  EXPECT_GT(ref.str().size(), 100000u);
  EXPECT_TRUE((*det)->face_detector_bytes() == ref.str());
}

TEST(LandmarkModel, ACutOffModelFileIsAnErrorNamingIt) {
  if (!std::filesystem::exists(kModel)) GTEST_SKIP() << kModel << " not here (Debian package libdlib-data)";
  const std::string cut = testing::TempDir() + "cut_model.dat";
  {
    std::ifstream in(kModel, std::ios::binary);
    std::string half(20'000'000, '\0');
    in.read(half.data(), static_cast<std::streamsize>(half.size()));
    std::ofstream(cut, std::ios::binary) << half;
  }
  moodflow::face::DetectorOptions opt;
  opt.predictor_path = cut;
  auto det = moodflow::face::LandmarkDetector::create(opt);
  ASSERT_FALSE(det);
  EXPECT_NE(det.status().message().find(cut), std::string::npos) << det.status().message();
  std::filesystem::remove(cut);
}
