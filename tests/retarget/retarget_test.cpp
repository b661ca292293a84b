// Retargeting on real clips (CREMA-D actor 1001, MEAD M030; neutral, happy, angry): keyshapes chosen from each
// expression's training frames reconstruct every tracked shape of its clip (held-out frames included) within 2% of
// the eye distance; the NNLS solutions on those real problems equal SciPy's scipy.optimize.nnls (an independent
// implementation) to 1e-8; through the whole per-frame pipeline (factor → NNLS → blend) with the suggested
// keymorphs, jawOpen follows the measured mouth opening and the happy clip smiles more than the neutral one.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "common/data.hpp"
#include "retarget_data.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/rig.hpp"
#include "retarget/model/contact_sheet.hpp"
#include "retarget/model/keyshapes.hpp"
#include <sys/wait.h>
#include "retarget/model/retargeter.hpp"

namespace moodflow {
namespace {


void check_reconstruction(const std::string& set, std::vector<Clip> clips) {
  Performer p = build(clips);
  const face::Points2& ref = p.t.face.reference_shape();
  const double iod = (ref.row(45) - ref.row(36)).norm();
  Nnls solver;
  for (std::size_t c = 0; c < clips.size(); ++c) {
    const Eigen::MatrixXd b = p.keyshapes[c].basis();
    Nnls nnls(b.transpose() * b);
    Eigen::VectorXd w = Eigen::VectorXd::Zero(b.cols());
    double sse = 0, worst_kkt = 0;
    for (const Eigen::VectorXd& x : p.shapes[c]) {
      const Eigen::VectorXd rhs = b.transpose() * x;
      nnls.solve(rhs, w);
      worst_kkt = std::max(worst_kkt, nnls.kkt_residual(rhs, w));
      sse += (b * w - x).squaredNorm() / 68.0;
    }
    const double rms = std::sqrt(sse / static_cast<double>(p.shapes[c].size())) / iod;
    std::printf("%s %-8s %2zu keyshapes, %3zu frames: keyshape reconstruction RMS %.2f%% of the eye distance, worst KKT %.1e\n",
                set.c_str(), clips[c].expression.c_str(), p.keyshapes[c].keyshapes.size(), p.shapes[c].size(), 100 * rms, worst_kkt);
    EXPECT_LE(rms, 0.02) << clips[c].expression;
    EXPECT_LT(worst_kkt, 1e-8);
  }
}

TEST(Retarget, KeyshapesReconstructCremaD1001) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  check_reconstruction("CREMA-D 1001", crema3());
}

TEST(Retarget, KeyshapesReconstructMeadM030) {
  MOODFLOW_SHARED_DATA(dir, "mead/M030/video");
  check_reconstruction("MEAD M030", mead3());
}

TEST(Retarget, NnlsAgreesWithScipyOnRealProblems) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  std::vector<Clip> clips = crema3();
  Performer p = build(clips);
  const fs::path in = fs::temp_directory_path() / ("moodflow_nnls_in_" + std::to_string(::getpid()));
  const fs::path out = fs::temp_directory_path() / ("moodflow_nnls_out_" + std::to_string(::getpid()));
  const Eigen::MatrixXd b = p.keyshapes[1].basis();  // happy
  std::vector<Eigen::VectorXd> ys;
  for (const auto& shapes : p.shapes)
    for (std::size_t i = 0; i < shapes.size(); i += 3) ys.push_back(shapes[i]);
  {
    std::ofstream f(in);
    f.precision(17);
    f << b.rows() << " " << b.cols() << " " << ys.size() << "\n";
    for (const auto& y : ys) {
      for (Eigen::Index r = 0; r < b.rows(); ++r)
        for (Eigen::Index c = 0; c < b.cols(); ++c) f << b(r, c) << " ";
      for (Eigen::Index r = 0; r < y.size(); ++r) f << y[r] << " ";
      f << "\n";
    }
  }
  // Debian's interpreter, where python3-scipy installs (not whatever python3 comes first on PATH).
  const std::string cmd = "/usr/bin/python3 " + std::string(MOODFLOW_SOURCE_DIR) + "/tests/retarget/scipy_nnls.py " + in.string() + " " + out.string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "SciPy (Debian python3-scipy, installed by scripts/install-deps.sh) is needed: " << cmd;
  std::ifstream f(out);
  Nnls nnls(b.transpose() * b);
  double worst = 0;
  for (const auto& y : ys) {
    Eigen::VectorXd ref(b.cols());
    for (Eigen::Index j = 0; j < b.cols(); ++j) f >> ref[j];
    Eigen::VectorXd w = Eigen::VectorXd::Zero(b.cols());
    nnls.solve(b.transpose() * y, w);
    worst = std::max(worst, (w - ref).norm() / std::max(1e-12, ref.norm()));
  }
  std::printf("NNLS vs scipy.optimize.nnls on %zu real problems (%lld x %lld): worst relative difference %.2e\n", ys.size(),
              static_cast<long long>(b.rows()), static_cast<long long>(b.cols()), worst);
  EXPECT_LT(worst, 1e-8);
  fs::remove(in);
  fs::remove(out);
}

TEST(Retarget, SuggestedKeymorphsOpenTheJawAndSmileWhereTheFaceDoes) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  std::vector<Clip> clips = crema3();
  Performer p = build(clips);
  auto r = retarget::Retargeter::create(p.t.face, p.t.model, p.keyshapes, p.keymorphs, Rig::arkit());
  ASSERT_TRUE(r) << r.status().message();
  const auto& rig = Rig::arkit();
  const int jaw = rig.index_of("jawOpen"), sl = rig.index_of("mouthSmileLeft"), sr = rig.index_of("mouthSmileRight");
  Eigen::VectorXd h(rig.size());
  std::vector<double> smile(clips.size(), 0.0);
  std::vector<double> opening, jaw_values;
  for (std::size_t c = 0; c < clips.size(); ++c) {
    bilinear::Factorizer f(p.t.model, {});
    int n = 0;
    for (std::size_t i = 0; i < clips[c].frames.size(); ++i) {
      ASSERT_TRUE(f.solve(clips[c].frames[i].y).is_ok());
      ASSERT_TRUE((*r)->solve(f.result().c).is_ok());
      for (int s = 0; s < (*r)->expressions(); ++s) EXPECT_LT((*r)->kkt(s), 1e-8);
      (*r)->blend(f.result().alpha, h);
      smile[c] += 0.5 * (h[sl] + h[sr]);
      ++n;
      const Eigen::VectorXd& x = p.shapes[c][i];
      opening.push_back(retarget::shape_features(x).v[0]);
      jaw_values.push_back(h[jaw]);
    }
    smile[c] /= n;
  }
  // Pearson correlation of jawOpen with the measured inner-lip gap over every frame.
  const Eigen::Map<const Eigen::VectorXd> a(opening.data(), static_cast<Eigen::Index>(opening.size()));
  const Eigen::Map<const Eigen::VectorXd> b(jaw_values.data(), static_cast<Eigen::Index>(jaw_values.size()));
  const Eigen::VectorXd da = a.array() - a.mean(), db = b.array() - b.mean();
  const double corr = da.dot(db) / std::max(1e-12, da.norm() * db.norm());
  std::printf("jawOpen vs measured mouth opening: r = %.2f over %zu frames; mean smile (L+R)/2: neutral %.3f, happy %.3f, angry %.3f\n",
              corr, opening.size(), smile[0], smile[1], smile[2]);
  EXPECT_GT(corr, 0.6);
  EXPECT_GT(smile[1], smile[0] + 0.05);
}


// The whole bundle and the nodes: keyshapes with crops and contact sheets, keymorphs suggested by the command line
// (`moodflow keymorphs suggest`), checked (`moodflow keymorphs check`, which must flag the paper's example of an
// inconsistency: a brow raise put on another channel in one keyshape), and the graph's per-frame chain
// face_tracker → bilinear_factor → nnls_retarget → expression_blend, which must give the library's values.
TEST(Retarget, BundleCommandLineAndNodes) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  std::vector<Clip> clips = crema3();
  Performer p = build(clips);
  const fs::path bundle = fs::temp_directory_path() / ("moodflow_retarget_bundle_" + std::to_string(::getpid()));
  fs::remove_all(bundle);
  ASSERT_TRUE(p.t.face.save(bundle.string()).is_ok());
  ASSERT_TRUE(p.t.model.save(bundle.string()).is_ok());
  for (std::size_t c = 0; c < clips.size(); ++c) {
    std::vector<retarget::KeyshapeFrame> frames;
    for (const auto& k : p.keyshapes[c].keyshapes) {
      const TrackedFrame& f = clips[c].frames[static_cast<std::size_t>(k.frame)];
      retarget::KeyshapeFrame kf{as_mat(f.video.get<VideoFrame>()).clone(), {}};
      for (int i = 0; i < 68; ++i) kf.points.emplace_back(static_cast<float>(f.points(i, 0)), static_cast<float>(f.points(i, 1)));
      frames.push_back(std::move(kf));
    }
    ASSERT_TRUE(retarget::write_keyshape_images(bundle.string(), p.keyshapes[c], frames).is_ok());
    EXPECT_TRUE(fs::exists(bundle / "keyshapes" / (clips[c].expression + "_sheet.png")));
    EXPECT_TRUE(fs::exists(bundle / p.keyshapes[c].keyshapes[0].image));
  }
  ASSERT_TRUE(retarget::save_keyshapes(bundle.string(), p.keyshapes).is_ok());
  const std::string mf = MOODFLOW_BINARY;
  ASSERT_EQ(std::system((mf + " keymorphs suggest " + bundle.string() + " > /dev/null").c_str()), 0);
  EXPECT_NE(std::system((mf + " keymorphs suggest " + bundle.string() + " 2> /dev/null").c_str()), 0);  // refuses to overwrite
  EXPECT_EQ(std::system((mf + " keymorphs check " + bundle.string() + " > /dev/null").c_str()), 0);
  // The paper's example: in one keyshape, the brow raise on another channel.
  auto morphs = retarget::load_keymorphs(bundle.string(), p.keyshapes, Rig::arkit());
  ASSERT_TRUE(morphs) << morphs.status().message();
  const auto& rig = Rig::arkit();
  int best_s = 0, best_i = 0;
  double best = -1;
  for (std::size_t s = 0; s < morphs->size(); ++s)
    for (Eigen::Index i = 0; i < (*morphs)[s].values.rows(); ++i)
      if ((*morphs)[s].values(i, rig.index_of("browInnerUp")) > best) best = (*morphs)[s].values(i, rig.index_of("browInnerUp")), best_s = static_cast<int>(s), best_i = static_cast<int>(i);
  ASSERT_GT(best, 0.5);
  auto edited = *morphs;
  edited[static_cast<std::size_t>(best_s)].values(best_i, rig.index_of("browInnerUp")) = 0;
  edited[static_cast<std::size_t>(best_s)].values(best_i, rig.index_of("cheekPuff")) = 1.0;
  ASSERT_TRUE(retarget::save_keymorphs(bundle.string(), p.keyshapes, edited, rig).is_ok());
  const std::string report = (bundle / "check.txt").string();
  EXPECT_EQ(WEXITSTATUS(std::system((mf + " keymorphs check " + bundle.string() + " > " + report).c_str())), 3);
  std::ifstream in(report);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(text.find(p.keyshapes[static_cast<std::size_t>(best_s)].expression + " keyshape " + std::to_string(best_i)), std::string::npos) << text;
  EXPECT_NE(text.find("cheekPuff"), std::string::npos) << text;
  // An unknown channel in the file is an error naming file:line.
  {
    std::ifstream km(bundle / "keymorphs.toml");
    std::string s((std::istreambuf_iterator<char>(km)), {});
    const auto at = s.find("jawOpen");
    ASSERT_NE(at, std::string::npos);
    std::string bad = s;
    bad.replace(at, 7, "jawOpun");
    std::ofstream(bundle / "keymorphs.toml", std::ios::trunc) << bad;
    auto r = retarget::load_keymorphs(bundle.string(), p.keyshapes, rig);
    ASSERT_FALSE(r);
    EXPECT_NE(r.status().message().find("keymorphs.toml:"), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find("jawOpun"), std::string::npos) << r.status().message();
  }
  ASSERT_TRUE(retarget::save_keymorphs(bundle.string(), p.keyshapes, p.keymorphs, rig).is_ok());

  // The nodes, on the happy clip, against the library.
  const Clip& happy = clips[1];
  const std::string perf = "performer = \"" + bundle.string() + "\"";
  auto tr = testing::NodeHarness::create("face_tracker", perf);
  auto fa = testing::NodeHarness::create("bilinear_factor", perf);
  auto nn = testing::NodeHarness::create("nnls_retarget", perf);
  auto bl = testing::NodeHarness::create("expression_blend", perf);
  for (auto* h : {&tr, &fa, &nn, &bl}) ASSERT_TRUE(*h && (**h)->open().is_ok());
  for (const TrackedFrame& f : happy.frames) {
    (*tr)->push("frames", f.video);
    ASSERT_TRUE((*tr)->run().is_ok());
  }
  for (const auto& o : (*tr)->output("face")) {
    (*fa)->push("face", o);
    ASSERT_TRUE((*fa)->run().is_ok());
  }
  for (const auto& e : (*fa)->output("expression")) {
    (*nn)->push("expression", e);
    ASSERT_TRUE((*nn)->run().is_ok());
  }
  for (const auto& w : (*nn)->output("weights")) {
    (*bl)->push("weights", w);
    ASSERT_TRUE((*bl)->run().is_ok());
  }
  const auto out = (*bl)->output("channels");
  ASSERT_EQ(out.size(), happy.frames.size());
  auto lib = retarget::Retargeter::create(p.t.face, p.t.model, p.keyshapes, p.keymorphs, rig);
  ASSERT_TRUE(lib);
  bilinear::Factorizer f(p.t.model, {30, 1e-6, 1.0});
  Eigen::VectorXd h(rig.size());
  double worst = 0;
  for (std::size_t i = 0; i < out.size(); ++i) {
    const auto& r = out[i].get<RigFrame>();
    ASSERT_TRUE(r.valid);
    ASSERT_EQ(r.names->size(), 52u);
    ASSERT_TRUE(f.solve(happy.frames[i].y).is_ok());
    ASSERT_TRUE((*lib)->solve(f.result().c).is_ok());
    (*lib)->blend(f.result().alpha, h);
    for (int c = 0; c < rig.size(); ++c) worst = std::max(worst, std::abs(r.values[static_cast<std::size_t>(c)] - h[c]));
  }
  EXPECT_LT(worst, 2e-3);  // float packets vs double library
  fs::remove_all(bundle);
}

}  // namespace
}  // namespace moodflow
