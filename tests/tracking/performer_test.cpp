// The performer model (paper §3.1, Eq. 1–3) without the tracker: truth from known similarity transforms of real
// landmark shapes, images moved by OpenCV's own cv::warpAffine (independent of the model's piecewise-affine warp),
// a known low-rank shape generator, empirical variances of the training configurations, and a bundle corrupted
// in every way the loader promises to catch.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/SVD>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>

#include "alloc_counter.hpp"
#include "face_fixtures.hpp"
#include "tracking/model/performer.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;
namespace fs = std::filesystem;

// A smooth random image (blurred noise): rich texture that bilinear interpolation reproduces closely.
cv::Mat smooth_noise(int w, int h, unsigned seed, double sigma = 2.5) {
  cv::Mat n(h, w, CV_32FC1);
  cv::RNG rng(seed);
  rng.fill(n, cv::RNG::UNIFORM, 0.0, 255.0);
  cv::Mat b;
  cv::GaussianBlur(n, b, cv::Size(0, 0), sigma);
  cv::Mat u8;
  cv::normalize(b, b, 0, 255, cv::NORM_MINMAX);
  b.convertTo(u8, CV_8UC1);
  return u8;
}

PerformerModel train_on_fixture(const PerformerOptions& o, const cv::Mat& image) {
  PerformerTrainer t(o);
  for (const Points2& s : fixture_shapes()) EXPECT_TRUE(t.add("crema1001_neu", image, s).is_ok());
  auto m = t.fit();
  EXPECT_TRUE(m) << m.status().message();
  return std::move(*m);
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void write_text(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::trunc) << s; }

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("moodflow_performer_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

TEST(PerformerModel, AlignmentRemovesKnownSimilarities) {
  const cv::Mat image = smooth_noise(480, 360, 1);
  const PerformerModel m = train_on_fixture({}, image);
  ASSERT_EQ(m.landmarks(), 68);
  ASSERT_GT(m.shape_components(), 2);
  // The reference is centred, has unit-order size and level eyes.
  const Points2& ref = m.reference_shape();
  EXPECT_LT(centroid(ref).norm(), 1e-9);
  EXPECT_NEAR(rms_size(ref), 1.0, 1e-9);
  EXPECT_NEAR(ref(36, 1), ref(45, 1), 1e-9);
  EXPECT_LT(ref(36, 0), ref(45, 0));

  std::mt19937 rng(7);
  std::uniform_real_distribution<double> scale(0.4, 2.5), angle(-60, 60), shift(-300, 300);
  PerformerModel::Workspace ws;
  FaceConfiguration base, moved;
  double worst_bs = 0, worst_scale = 0, worst_angle = 0;
  for (const Points2& s : fixture_shapes()) {
    ASSERT_TRUE(m.configure_shape(s, ws, base).is_ok());
    for (int k = 0; k < 10; ++k) {
      const Similarity t = make_similarity(scale(rng), angle(rng), shift(rng), shift(rng));
      ASSERT_TRUE(m.configure_shape(t.apply(s), ws, moved).is_ok());
      worst_bs = std::max(worst_bs, (moved.b_s - base.b_s).norm() / std::max(base.b_s.norm(), 1e-3));
      // to_model(T(p)) = base.to_model(p): the recovered similarity undoes T exactly.
      worst_scale = std::max(worst_scale, std::abs(moved.to_model.scale * t.scale / base.to_model.scale - 1.0));
      worst_angle = std::max(worst_angle, angle_diff_deg((moved.to_model.angle_rad() + t.angle_rad()) * kDeg,
                                                         base.to_model.angle_rad() * kDeg));
    }
  }
  EXPECT_LT(worst_bs, 1e-9);
  EXPECT_LT(worst_scale, 1e-9);
  EXPECT_LT(worst_angle, 1e-7);
}

TEST(PerformerModel, TextureFollowsTheFaceThroughAnIndependentImageWarp) {
  const cv::Mat image = smooth_noise(480, 360, 2);
  const PerformerModel m = train_on_fixture({}, image);
  PerformerModel::Workspace ws;
  FaceConfiguration base, moved;
  const Points2& s = fixture_shapes()[5];
  ASSERT_TRUE(m.configure(image, s, ws, base).is_ok());
  ASSERT_EQ(base.b_g.size(), m.texture_components());
  Eigen::VectorXd g0(m.texture_pca().dims()), g1(m.texture_pca().dims());
  m.warp().to_vector(ws.patch, g0);
  struct Move {
    double scale, angle, tx, ty;
  };
  for (const Move mv : {Move{1.0, 0, 37.3, -12.6}, Move{0.7, 20, 60, 40}, Move{1.6, -15, 200, 120},
                        Move{1.2, 35, -40, 10}}) {
    // Move the image with OpenCV (rotation about the face centre), and the landmarks with the same matrix.
    const Eigen::Vector2d c = centroid(s);
    cv::Mat a = cv::getRotationMatrix2D(cv::Point2f(static_cast<float>(c.x()), static_cast<float>(c.y())), mv.angle,
                                        mv.scale);
    a.at<double>(0, 2) += mv.tx;
    a.at<double>(1, 2) += mv.ty;
    cv::Mat out;
    cv::warpAffine(image, out, a, cv::Size(960, 720), cv::INTER_CUBIC, cv::BORDER_REPLICATE);
    Points2 t(68, 2);
    for (int i = 0; i < 68; ++i) {
      t(i, 0) = a.at<double>(0, 0) * s(i, 0) + a.at<double>(0, 1) * s(i, 1) + a.at<double>(0, 2);
      t(i, 1) = a.at<double>(1, 0) * s(i, 0) + a.at<double>(1, 1) * s(i, 1) + a.at<double>(1, 2);
    }
    ASSERT_TRUE(m.configure(out, t, ws, moved).is_ok());
    m.warp().to_vector(ws.patch, g1);
    // Normalised gray (unit variance): what is left is interpolation error, some percent of the signal.
    const double rel = (g1 - g0).norm() / g0.norm();
    EXPECT_LT(rel, 0.12) << "scale " << mv.scale << " angle " << mv.angle;
    EXPECT_LT((moved.b_s - base.b_s).norm(), 1e-9);
    EXPECT_LT((moved.b_g - base.b_g).norm() / base.b_g.norm(), 0.12) << "scale " << mv.scale;
    // The gray statistics are those of the same face: the mean is unchanged by a geometric move.
    EXPECT_NEAR(moved.gray.mean, base.gray.mean, 2.0);
  }
}

TEST(PerformerModel, ShapeWeightBalancesTheEmpiricalVariances) {
  // Texture that changes with the frame, so the texture PCA has several components.
  PerformerTrainer t;
  std::vector<cv::Mat> images;
  for (std::size_t i = 0; i < fixture_shapes().size(); ++i) {
    images.push_back(smooth_noise(480, 360, static_cast<unsigned>(10 + i % 5)));
    ASSERT_TRUE(t.add("clip", images.back(), fixture_shapes()[i]).is_ok());
  }
  auto m = t.fit();
  ASSERT_TRUE(m) << m.status().message();
  const int ks = m->shape_components(), kg = m->texture_components();
  ASSERT_GT(kg, 1);
  PerformerModel::Workspace ws;
  FaceConfiguration c;
  Eigen::MatrixXd ys(static_cast<Eigen::Index>(images.size()), ks + kg);
  for (std::size_t i = 0; i < images.size(); ++i) {
    ASSERT_TRUE(m->configure(images[i], fixture_shapes()[i], ws, c).is_ok());
    ys.row(static_cast<Eigen::Index>(i)) = c.y.transpose();
  }
  const Eigen::MatrixXd centred = ys.rowwise() - ys.colwise().mean();
  const double var_shape = centred.leftCols(ks).squaredNorm(), var_tex = centred.rightCols(kg).squaredNorm();
  EXPECT_NEAR(var_shape / var_tex, PerformerOptions{}.shape_variance_ratio, 1e-8);
  // Training configurations reproduce the PCA's own variances (Σ eigenvalues × (n − 1)).
  EXPECT_NEAR(var_tex / ((images.size() - 1) * m->texture_pca().eigenvalues().sum()), 1.0, 1e-6);

  PerformerOptions fixed;
  fixed.shape_weight = 250.0;
  PerformerTrainer t2(fixed);
  for (std::size_t i = 0; i < images.size(); ++i) ASSERT_TRUE(t2.add("clip", images[i], fixture_shapes()[i]).is_ok());
  auto m2 = t2.fit();
  ASSERT_TRUE(m2);
  EXPECT_TRUE((m2->shape_weights().array() == 250.0).all());
}

TEST(PerformerModel, RecoversAKnownLowRankShapeModel) {
  // Generator: a real mean shape plus three known modes orthogonal to the similarity tangent space (so pose and
  // expression do not mix), random coefficients, then a random pose per sample.
  const Points2 mean = normalise(fixture_shapes().front());
  const Eigen::VectorXd m0 = to_shape_vector(mean);
  const int d = static_cast<int>(m0.size());
  Eigen::MatrixXd tangent(d, 4);
  for (int i = 0; i < d / 2; ++i) {
    tangent.row(2 * i) << mean(i, 0), -mean(i, 1), 1, 0;
    tangent.row(2 * i + 1) << mean(i, 1), mean(i, 0), 0, 1;
  }
  std::mt19937 rng(3);
  std::normal_distribution<double> gauss;
  Eigen::MatrixXd raw(d, 3);
  for (int i = 0; i < d; ++i)
    for (int j = 0; j < 3; ++j) raw(i, j) = gauss(rng);
  Eigen::MatrixXd all(d, 7);
  all << tangent, raw;
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(all);
  const Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(d, 7);
  const Eigen::MatrixXd modes = q.rightCols(3);  // orthonormal, ⊥ the tangent space
  const Eigen::Vector3d sd(0.08, 0.04, 0.02);    // per-mode std-dev (unit-size shape)

  PerformerOptions o;
  o.shape_variance = 0.999;
  PerformerTrainer t(o);
  const cv::Mat image = smooth_noise(640, 480, 4);
  std::uniform_real_distribution<double> scale(80, 160), angle(-25, 25), shift(200, 300);
  for (int n = 0; n < 300; ++n) {
    const Eigen::Vector3d c(sd.x() * gauss(rng), sd.y() * gauss(rng), sd.z() * gauss(rng));
    const Points2 canon = from_shape_vector(Eigen::VectorXd(m0 + modes * c));
    const Similarity pose = make_similarity(scale(rng), angle(rng), shift(rng), shift(rng) - 60);
    ASSERT_TRUE(t.add("gen", image, pose.apply(canon)).is_ok());
  }
  auto m = t.fit();
  ASSERT_TRUE(m) << m.status().message();
  EXPECT_EQ(m->shape_components(), 3);
  // Principal angles between the fitted and the true subspace (alignment shrinks a shape by a second-order
  // amount, so the subspaces agree to about sd²).
  const Eigen::MatrixXd& p = m->shape_pca().basis();
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(modes.transpose() * p);
  EXPECT_GT(svd.singularValues().minCoeff(), std::cos(1.0 / kDeg));
  // Eigenvalues: the generator's variances in the reference's units (the mean has unit RMS size over 68 points,
  // the generator's over its normalised shape: the same).
  const Eigen::VectorXd& ev = m->shape_pca().eigenvalues();
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(std::sqrt(ev[j]) / sd[j], 1.0, 0.2) << "mode " << j;
}

TEST(PerformerModel, BadTrainingInputIsAnError) {
  PerformerTrainer t;
  const cv::Mat image = smooth_noise(480, 360, 5);
  EXPECT_FALSE(t.fit());  // no frames
  Points2 bad = fixture_shapes().front();
  bad(3, 1) = NAN;
  EXPECT_FALSE(t.add("c", image, bad).is_ok());
  EXPECT_FALSE(t.add("c", cv::Mat(), fixture_shapes().front()).is_ok());
  ASSERT_TRUE(t.add("c", image, fixture_shapes().front()).is_ok());
  EXPECT_FALSE(t.add("c", image, fixture_shapes().front().topRows(60)).is_ok());
  EXPECT_FALSE(t.fit());  // one frame
}

TEST(PerformerBundle, RoundTripKeepsOtherTablesAndReproducesConfigurations) {
  const cv::Mat image = smooth_noise(480, 360, 6);
  const PerformerModel m = train_on_fixture({}, image);
  const fs::path dir = temp_dir("roundtrip");
  fs::create_directories(dir);
  write_text(dir / "performer.toml", "format = \"moodflow-performer\"\n[bilinear]\nexpressions = [\"neutral\"]\n");
  ASSERT_TRUE(m.save(dir.string()).is_ok());
  EXPECT_NE(read_text(dir / "performer.toml").find("[bilinear]"), std::string::npos);
  auto l = PerformerModel::load(dir.string());
  ASSERT_TRUE(l) << l.status().message();
  EXPECT_EQ(l->shape_components(), m.shape_components());
  EXPECT_EQ(l->texture_components(), m.texture_components());
  ASSERT_EQ(l->training_clips().size(), 1u);
  EXPECT_EQ(l->training_clips()[0].first, "crema1001_neu");
  EXPECT_EQ(l->training_clips()[0].second, 20);
  PerformerModel::Workspace w1, w2;
  FaceConfiguration a, b;
  for (const Points2& s : fixture_shapes()) {
    ASSERT_TRUE(m.configure(image, s, w1, a).is_ok());
    ASSERT_TRUE(l->configure(image, s, w2, b).is_ok());
    EXPECT_LT((a.y - b.y).norm(), 1e-9 * (1 + a.y.norm()));
  }
  fs::remove_all(dir);
}

TEST(PerformerBundle, EveryKindOfDamageIsAnErrorNamingTheFile) {
  const cv::Mat image = smooth_noise(480, 360, 8);
  const PerformerModel m = train_on_fixture({}, image);
  const fs::path good = temp_dir("good");
  ASSERT_TRUE(m.save(good.string()).is_ok());
  const std::string manifest = read_text(good / "performer.toml");

  auto damaged = [&](const std::string& name, auto&& damage) {
    const fs::path d = temp_dir(name);
    fs::copy(good, d, fs::copy_options::recursive);
    damage(d);
    auto r = PerformerModel::load(d.string());
    std::string msg = r ? std::string("(loaded)") : r.status().message();
    fs::remove_all(d);
    return msg;
  };
  auto edit = [&](const std::string& from, const std::string& to) {
    return [=](const fs::path& d) {
      std::string s = manifest;
      const auto at = s.find(from);
      ASSERT_NE(at, std::string::npos) << from;
      s.replace(at, from.size(), to);
      write_text(d / "performer.toml", s);
    };
  };
  const std::string ks = std::to_string(m.shape_components());

  std::string msg = damaged("nomanifest", [](const fs::path& d) { fs::remove(d / "performer.toml"); });
  EXPECT_NE(msg.find("no performer.toml"), std::string::npos) << msg;
  msg = damaged("syntax", [](const fs::path& d) { write_text(d / "performer.toml", "format = \"moodflow-performer\"\n[face\n"); });
  EXPECT_NE(msg.find("performer.toml:2:"), std::string::npos) << msg;
  msg = damaged("format", edit("format = 'moodflow-performer'", "format = 'something-else'"));
  EXPECT_NE(msg.find("not a performer bundle"), std::string::npos) << msg;
  msg = damaged("version", edit("version = 1", "version = 99"));
  EXPECT_NE(msg.find("performer.toml:"), std::string::npos) << msg;
  EXPECT_NE(msg.find("version 99 is not supported"), std::string::npos) << msg;
  msg = damaged("components", edit("shape_components = " + ks, "shape_components = " + std::to_string(m.shape_components() + 1)));
  EXPECT_NE(msg.find("face_shape.pca"), std::string::npos) << msg;
  EXPECT_NE(msg.find("performer.toml:"), std::string::npos) << msg;
  msg = damaged("patch", edit("patch_width = 64", "patch_width = 48"));
  EXPECT_NE(msg.find("face_texture.pca"), std::string::npos) << msg;
  msg = damaged("weight", edit("shape_weights = [ ", "shape_weights = [ nan, "));
  EXPECT_NE(msg.find("shape_weights"), std::string::npos) << msg;
  msg = damaged("truncated", [](const fs::path& d) { fs::resize_file(d / "face_texture.pca", fs::file_size(d / "face_texture.pca") / 2); });
  EXPECT_NE(msg.find("face_texture.pca"), std::string::npos) << msg;
  msg = damaged("flipped", [](const fs::path& d) {
    std::fstream f(d / "face_shape.pca", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(200);
    f.put('\x7f');
  });
  EXPECT_NE(msg.find("face_shape.pca"), std::string::npos) << msg;
  msg = damaged("missing", [](const fs::path& d) { fs::remove(d / "face_texture.pca"); });
  EXPECT_NE(msg.find("face_texture.pca"), std::string::npos) << msg;
  fs::remove_all(good);
}

TEST(PerformerModel, ConfigureAllocatesNothingOnceWarm) {
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  const cv::Mat image = smooth_noise(480, 360, 9);
  const PerformerModel m = train_on_fixture({}, image);
  PerformerModel::Workspace ws;
  FaceConfiguration c;
  // Warm up with the largest face, then frames of varying size and position.
  ASSERT_TRUE(m.configure(image, make_similarity(1.3, 0, -60, -40).apply(fixture_shapes()[0]), ws, c).is_ok());
  long allocs = 0;
  for (std::size_t i = 0; i < fixture_shapes().size(); ++i) {
    const Points2 s = make_similarity(0.8 + 0.02 * static_cast<double>(i), 3.0 * static_cast<double>(i), 5, 3)
                          .apply(fixture_shapes()[i]);
    test::AllocScope scope;
    ASSERT_TRUE(m.configure(image, s, ws, c).is_ok());
    allocs += scope.count();
  }
  EXPECT_EQ(allocs, 0);
}

}  // namespace
}  // namespace moodflow::face
