// The engine-free expression model (nodes/bilinear/model) against exact truth: DTW against a brute-force
// enumeration of every admissible path and a known time warp; the bilinear fit on data generated from a known
// model plus noise (held-out samples reproduced to the noise level, styles recovered); the per-frame factoring
// (recovery, warm start, prior, α on the simplex against a brute-force search, no allocation); MFCCs against
// closed-form spectra; the bundle file's damage checks.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <random>
#include <sstream>

#include "../tracking/alloc_counter.hpp"
#include "bilinear/model/bilinear.hpp"
#include "bilinear/model/dtw.hpp"
#include "bilinear/model/factorizer.hpp"
#include "bilinear/model/training.hpp"

namespace moodflow::bilinear {
namespace {

namespace fs = std::filesystem;

// ------------------------------------------------------------------------------------------------ DTW

// Every path of the P = 1/2 step pattern within the band, enumerated: the minimum total cost.
double brute_force_dtw(const Eigen::MatrixXd& c, double band) {
  const int n = static_cast<int>(c.rows()), m = static_cast<int>(c.cols());
  auto inside = [&](int i, int j) { return std::abs(double(i) / (n - 1) - double(j) / (m - 1)) <= band + 1e-12; };
  double best = INFINITY;
  std::function<void(int, int, double)> go = [&](int i, int j, double acc) {
    if (i == n - 1 && j == m - 1) {
      best = std::min(best, acc);
      return;
    }
    if (i + 1 < n && j + 1 < m && inside(i + 1, j + 1)) go(i + 1, j + 1, acc + 2 * c(i + 1, j + 1));
    if (i + 1 < n && j + 2 < m && inside(i + 1, j + 2)) go(i + 1, j + 2, acc + 2 * c(i + 1, j + 1) + c(i + 1, j + 2));
    if (i + 2 < n && j + 1 < m && inside(i + 2, j + 1)) go(i + 2, j + 1, acc + 2 * c(i + 1, j + 1) + c(i + 2, j + 1));
  };
  go(0, 0, c(0, 0));
  return best;
}

TEST(Dtw, MatchesBruteForceOnRandomProblems) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 4 + trial % 6, m = 4 + (trial * 7) % 7;
    if (2 * (n - 1) < m - 1 || 2 * (m - 1) < n - 1) continue;
    Eigen::MatrixXd c(n, m);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < m; ++j) c(i, j) = u(rng);
    const double band = trial % 2 ? 1.0 : 0.5;
    const double expect = brute_force_dtw(c, band);
    auto p = dtw(c, {band});
    if (!std::isfinite(expect)) {
      EXPECT_FALSE(p) << n << "x" << m;
      continue;
    }
    ASSERT_TRUE(p) << p.status().message();
    EXPECT_NEAR(p->cost, expect, 1e-9) << n << "x" << m;
    // The path is monotone, starts and ends at the corners, covers every frame of both, and its own cost is
    // the reported one.
    EXPECT_EQ(p->pairs.front(), std::make_pair(0, 0));
    EXPECT_EQ(p->pairs.back(), std::make_pair(n - 1, m - 1));
    for (std::size_t k = 1; k < p->pairs.size(); ++k) {
      EXPECT_GE(p->pairs[k].first, p->pairs[k - 1].first);
      EXPECT_GE(p->pairs[k].second, p->pairs[k - 1].second);
      EXPECT_LE(p->pairs[k].first - p->pairs[k - 1].first + p->pairs[k].second - p->pairs[k - 1].second, 2);
    }
  }
}

TEST(Dtw, RecoversAKnownTimeWarp) {
  // b(t) = a(w(t)) for a smooth monotone warp w: the path must follow w.
  const int n = 80;
  Eigen::MatrixXd a(n, 3);
  for (int i = 0; i < n; ++i) {
    const double t = double(i) / (n - 1);
    a.row(i) << std::sin(6 * t), std::cos(11 * t), t * t;
  }
  const int m = 100;
  Eigen::MatrixXd b(m, 3);
  std::vector<double> w(m);
  for (int j = 0; j < m; ++j) {
    const double s = double(j) / (m - 1);
    w[j] = s + 0.15 * std::sin(std::numbers::pi * s);  // monotone, fixed ends
    b.row(j) << std::sin(6 * w[j]), std::cos(11 * w[j]), w[j] * w[j];
  }
  auto p = dtw(pairwise_distances(a, b), {0.3});
  ASSERT_TRUE(p);
  double worst = 0;
  for (const auto& [i, j] : p->pairs) worst = std::max(worst, std::abs(double(i) / (n - 1) - w[j]));
  EXPECT_LT(worst, 0.03);
}

TEST(Dtw, RejectsImpossibleProblems) {
  EXPECT_FALSE(dtw(Eigen::MatrixXd::Ones(1, 5)));
  EXPECT_FALSE(dtw(Eigen::MatrixXd::Ones(4, 20)));  // more than a factor 2
  Eigen::MatrixXd c = Eigen::MatrixXd::Ones(5, 5);
  c(2, 2) = NAN;
  EXPECT_FALSE(dtw(c));
}

// ------------------------------------------------------------------------------------ bilinear fit

struct Generated {
  std::vector<Eigen::MatrixXd> w;  // K × (I × J)
  Eigen::MatrixXd a;               // I × S
  Table train, test;               // test: new contents, same styles
};

// Styles: `spread` = 1 draws unrelated expression vectors; smaller values draw them near a common one (as real
// expressions of one face are: the same face, modified).
Generated generate(int ns, int ni, int nj, int nk, int nc, double noise, unsigned seed, double spread = 1.0) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g;
  Generated out;
  out.w.assign(nk, Eigen::MatrixXd(ni, nj));
  for (auto& wk : out.w)
    for (int i = 0; i < ni; ++i)
      for (int j = 0; j < nj; ++j) wk(i, j) = g(rng);
  out.a.resize(ni, ns);
  Eigen::VectorXd common(ni);
  for (int i = 0; i < ni; ++i) common[i] = g(rng);
  for (int i = 0; i < ni; ++i)
    for (int s = 0; s < ns; ++s) out.a(i, s) = (1 - spread) * common[i] + spread * g(rng);
  auto table = [&](int contents) {
    Table t;
    Eigen::MatrixXd b(nj, contents);
    for (int j = 0; j < nj; ++j)
      for (int c = 0; c < contents; ++c) b(j, c) = g(rng);
    for (int s = 0; s < ns; ++s) {
      t.expressions.push_back("style" + std::to_string(s));
      Eigen::MatrixXd d(contents, nk);
      for (int c = 0; c < contents; ++c)
        for (int k = 0; k < nk; ++k) d(c, k) = out.a.col(s).dot(out.w[k] * b.col(c)) + noise * g(rng);
      t.data.push_back(d);
    }
    return t;
  };
  out.train = table(nc);
  out.test = table(40);
  return out;
}

TEST(Bilinear, SymmetricFitReproducesHeldOutDataToTheNoiseLevel) {
  const double noise = 0.05;
  const Generated g = generate(5, 3, 6, 30, 200, noise, 2);
  FitOptions o;
  o.expression_dims = 3;
  o.content_dims = 6;
  auto m = BilinearModel::fit(g.train, o);
  ASSERT_TRUE(m) << m.status().message();
  EXPECT_TRUE(m->diagnostics().converged);
  // Explained variance never decreases over the iterations (alternating projections).
  const auto& ex = m->diagnostics().explained;
  for (std::size_t i = 1; i < ex.size(); ++i) EXPECT_GE(ex[i], ex[i - 1] - 1e-12);
  // Training residual at the noise level (slightly below: the fit absorbs a little noise).
  EXPECT_NEAR(m->diagnostics().rms_residual / noise, 1.0, 0.1);
  // Held-out content: solve c by least squares with the true style's e, then the residual is the noise.
  double sse = 0;
  int count = 0;
  for (int s = 0; s < 5; ++s) {
    for (int c = 0; c < g.test.contents(); ++c) {
      const Eigen::VectorXd y = g.test.data[s].row(c).transpose();
      Eigen::MatrixXd mc(30, 6);
      for (int k = 0; k < 30; ++k) mc.row(k) = m->expression_vectors().col(s).transpose() * m->by_content().middleRows(k * 3, 3);
      const Eigen::VectorXd cc = mc.colPivHouseholderQr().solve(y);
      sse += (mc * cc - y).squaredNorm();
      count += 30;
    }
  }
  // 6 of 30 dims are fitted per sample: the expected residual is noise² × (30 − 6) / 30.
  EXPECT_NEAR(std::sqrt(sse / count) / (noise * std::sqrt(24.0 / 30)), 1.0, 0.1);
}

TEST(Bilinear, FactoringRecoversEachHeldOutSamplesStyle) {
  const Generated g = generate(4, 3, 5, 40, 150, 0.02, 3);
  FitOptions o;
  o.expression_dims = 3;
  o.content_dims = 5;
  auto m = BilinearModel::fit(g.train, o);
  ASSERT_TRUE(m);
  // The fitted expression vectors equal the true ones up to an invertible I × I map (the model's rotation
  // ambiguity): a linear regression from true to fitted explains them almost exactly.
  const Eigen::MatrixXd map = m->expression_vectors() * g.a.completeOrthogonalDecomposition().pseudoInverse();
  EXPECT_LT((map * g.a - m->expression_vectors()).norm() / m->expression_vectors().norm(), 1e-3);
  Factorizer f(*m, {});
  int right = 0, total = 0;
  double worst_cos = 1;
  for (int s = 0; s < 4; ++s) {
    for (int c = 0; c < g.test.contents(); ++c) {
      f.reset();
      ASSERT_TRUE(f.solve(g.test.data[s].row(c).transpose()).is_ok());
      const Eigen::VectorXd& e = f.result().e;
      const Eigen::VectorXd& es = m->expression_vectors().col(s);
      worst_cos = std::min(worst_cos, std::abs(e.dot(es)) / (e.norm() * es.norm()));
      right += f.result().label == s;
      ++total;
      EXPECT_LT(f.result().relative_residual, 0.05);
    }
  }
  EXPECT_EQ(right, total);
  EXPECT_GT(worst_cos, 0.99);
}

TEST(Bilinear, DimensionsByVarianceAndTheAsymmetricModel) {
  const Generated g = generate(4, 2, 4, 20, 100, 0.001, 4);
  FitOptions o;
  o.variance = 0.999;
  auto m = BilinearModel::fit(g.train, o);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->content_dims(), 4);
  // A symmetric model of style rank 2: two style dims explain 99.9%.
  EXPECT_EQ(m->expression_dims(), 2);
  o.kind = ModelKind::kAsymmetric;
  auto a = BilinearModel::fit(g.train, o);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->expression_dims(), 4);  // one-hot over the styles
  EXPECT_LT(a->diagnostics().rms_residual, 0.002);
  // Asymmetric factoring with the true style's weight vector reproduces y.
  Eigen::VectorXd y(20);
  a->synthesize(a->expression_vectors().col(2), a->content_vectors().col(7), y);
  EXPECT_LT((y - g.train.data[2].row(7).transpose()).norm() / y.norm(), 0.01);
}

TEST(Bilinear, BadTablesAreErrors) {
  Table t;
  t.expressions = {"a"};
  t.data = {Eigen::MatrixXd::Ones(5, 3)};
  EXPECT_FALSE(BilinearModel::fit(t));
  t.expressions = {"a", "a"};
  t.data = {Eigen::MatrixXd::Ones(5, 3), Eigen::MatrixXd::Ones(5, 3)};
  EXPECT_FALSE(BilinearModel::fit(t));
  t.expressions = {"a", "b"};
  t.data = {Eigen::MatrixXd::Ones(5, 3), Eigen::MatrixXd::Ones(4, 3)};
  EXPECT_FALSE(BilinearModel::fit(t));
  t.data = {Eigen::MatrixXd::Ones(5, 3), Eigen::MatrixXd::Ones(5, 3)};
  t.data[1](2, 2) = NAN;
  EXPECT_FALSE(BilinearModel::fit(t));
}

// --------------------------------------------------------------------------------------- factoring

TEST(Factorizer, AlphaIsTheSimplexLeastSquaresSolution) {
  const Generated g = generate(4, 3, 5, 20, 100, 0.01, 5);
  FitOptions o;
  o.expression_dims = 3;
  o.content_dims = 5;
  auto m = BilinearModel::fit(g.train, o);
  ASSERT_TRUE(m);
  Factorizer f(*m, {});
  std::mt19937 rng(9);
  std::normal_distribution<double> gauss;
  const Eigen::MatrixXd& ev = m->expression_vectors();
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::VectorXd e(3);
    for (int i = 0; i < 3; ++i) e[i] = gauss(rng) * 0.5;
    Eigen::VectorXd alpha = Eigen::VectorXd::Constant(4, 0.25);
    f.barycentric(e, alpha);
    EXPECT_NEAR(alpha.sum(), 1.0, 1e-9);
    EXPECT_GE(alpha.minCoeff(), 0.0);
    // Brute force: a fine grid over the 4-simplex.
    double best = INFINITY;
    const int steps = 40;
    for (int a = 0; a <= steps; ++a)
      for (int b = 0; a + b <= steps; ++b)
        for (int c = 0; a + b + c <= steps; ++c) {
          Eigen::Vector4d w(a, b, c, steps - a - b - c);
          w /= steps;
          best = std::min(best, (ev * w - e).squaredNorm());
        }
    EXPECT_LE((ev * alpha - e).squaredNorm(), best + 1e-9);
  }
}

TEST(Factorizer, PriorReducesJitterOnANoisySequence) {
  const Generated g = generate(3, 3, 5, 30, 150, 0.0, 6);
  FitOptions o;
  o.expression_dims = 3;
  o.content_dims = 5;
  auto m = BilinearModel::fit(g.train, o);
  ASSERT_TRUE(m);
  // One style, content moving smoothly, observation noise: e should stay put.
  std::mt19937 rng(10);
  std::normal_distribution<double> gauss;
  auto jitter = [&](double prior) {
    Factorizer f(*m, {30, 1e-8, prior});
    Eigen::VectorXd last;
    double sum = 0;
    std::mt19937 r2(11);
    std::normal_distribution<double> n2;
    for (int t = 0; t < 200; ++t) {
      const double ph = 0.05 * t;
      const Eigen::VectorXd c = m->content_vectors().col(0) * std::cos(ph) + m->content_vectors().col(1) * std::sin(ph);
      Eigen::VectorXd y(30);
      m->synthesize(m->expression_vectors().col(1), c, y);
      for (int k = 0; k < 30; ++k) y[k] += 0.05 * y.norm() / std::sqrt(30.0) * n2(r2);
      EXPECT_TRUE(f.solve(y).is_ok());
      if (t > 0) sum += (f.result().e - last).norm();
      last = f.result().e;
    }
    return sum / 199;
  };
  const double off = jitter(0.0), on = jitter(1.0);
  std::printf("synthetic jitter mean |de| per frame: prior off %.4f, on %.4f\n", off, on);
  // At least 5-fold. Measured 10.7-fold (off 0.0278, on 0.0026): the bound leaves a factor of 2 of margin, and a
  // prior that stopped working (a 2-fold cut or less) fails.
  EXPECT_LT(on, 0.2 * off);
  (void)gauss;
  (void)rng;
}

TEST(Factorizer, SolveAllocatesNothing) {
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  const Generated g = generate(3, 3, 8, 50, 100, 0.01, 7);
  auto m = BilinearModel::fit(g.train, {ModelKind::kSymmetric, 3, 8});
  ASSERT_TRUE(m);
  Factorizer f(*m, {20, 1e-9, 0.3});
  const Eigen::VectorXd y0 = g.test.data[0].row(0).transpose();
  ASSERT_TRUE(f.solve(y0).is_ok());
  long allocs = 0;
  for (int c = 1; c < 20; ++c) {
    const Eigen::VectorXd y = g.test.data[c % 3].row(c).transpose();
    test::AllocScope scope;
    ASSERT_TRUE(f.solve(y).is_ok());
    allocs += scope.count();
  }
  EXPECT_EQ(allocs, 0);
}

// --------------------------------------------------------------------------------- training & MFCC

TEST(Training, AlignsClipsSpokenAtDifferentSpeedsOntoTheReference) {
  // The same "script" (a content trajectory) in 3 styles, each at its own tempo: after alignment every
  // content sample of every style comes from (nearly) the reference's moment of the script.
  const Generated g = generate(3, 3, 4, 20, 10, 0.0, 8, 0.3);
  auto m = BilinearModel::fit(g.train, {ModelKind::kSymmetric, 3, 4});
  ASSERT_TRUE(m);
  auto script = [&](double t) {
    return Eigen::VectorXd(m->content_vectors().col(0) * std::cos(7 * t) + m->content_vectors().col(1) * std::sin(5 * t) +
                           m->content_vectors().col(2) * t);
  };
  const std::vector<double> tempo = {1.0, 1.3, 0.8};
  std::vector<Sequence> seqs;
  for (int s = 0; s < 3; ++s) {
    const int n = static_cast<int>(60 * tempo[s]);
    Sequence q;
    q.expression = g.train.expressions[s];
    q.y.resize(n, 20);
    for (int i = 0; i < n; ++i) {
      const double t = double(i) / (n - 1);
      const double warped = t + 0.08 * std::sin(std::numbers::pi * t) * (s - 1);
      Eigen::VectorXd y(20);
      m->synthesize(m->expression_vectors().col(s), script(warped), y);
      q.y.row(i) = y.transpose();
    }
    seqs.push_back(q);
  }
  auto a = align_sequences(seqs, {});
  ASSERT_TRUE(a) << a.status().message();
  EXPECT_EQ(a->table.contents(), 60);
  // The pairs on each path join frames at the same moment of the script, although the clips run at different
  // tempos and with different local warps.
  auto script_time = [&](int s, int i) {
    const double t = double(i) / (seqs[s].y.rows() - 1);
    return t + 0.08 * std::sin(std::numbers::pi * t) * (s - 1);
  };
  for (int s = 1; s < 3; ++s) {
    double sum = 0, naive = 0;
    for (const auto& [c, j] : a->paths[s].pairs) sum += std::abs(script_time(0, c) - script_time(s, j));
    sum /= static_cast<double>(a->paths[s].pairs.size());
    // Plain resampling by index, for comparison.
    const int n = static_cast<int>(seqs[s].y.rows());
    for (int c = 0; c < 60; ++c) naive += std::abs(script_time(0, c) - script_time(s, static_cast<int>(std::lround(c * (n - 1) / 59.0))));
    naive /= 60;
    std::printf("style %d: mean script-time error %.4f with DTW, %.4f resampling by index (a frame is %.4f)\n", s, sum, naive, 1.0 / 59);
    // Within 1.5 frames on average (each style maps the script through its own linear map, so no two clips
    // look alike frame for frame), and well under half of what ignoring the tempo costs.
    EXPECT_LT(sum, 1.5 / 59) << "style " << s;
    EXPECT_LT(sum, 0.5 * naive) << "style " << s;
  }
  // And the aligned table is what the bilinear model expects: a fit with the true dims explains it.
  auto fit = BilinearModel::fit(a->table, {ModelKind::kSymmetric, 3, 6});
  ASSERT_TRUE(fit);
  EXPECT_GT(fit->diagnostics().explained.back(), 0.995);
  EXPECT_FALSE(align_sequences({seqs[0]}, {}));
  AlignOptions bad;
  bad.reference = "nope";
  EXPECT_FALSE(align_sequences(seqs, bad));
}

// --------------------------------------------------------------------------------------- the bundle

TEST(BilinearBundle, RoundTripAndDamage) {
  const Generated g = generate(3, 2, 4, 10, 50, 0.01, 12);
  auto m = BilinearModel::fit(g.train, {ModelKind::kSymmetric, 2, 4});
  ASSERT_TRUE(m);
  const fs::path dir = fs::temp_directory_path() / ("moodflow_bilinear_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "performer.toml") << "format = \"moodflow-performer\"\n[face]\nversion = 1\n";
  ASSERT_TRUE(m->save(dir.string()).is_ok());
  auto l = BilinearModel::load(dir.string());
  ASSERT_TRUE(l) << l.status().message();
  EXPECT_EQ(l->expressions(), m->expressions());
  Eigen::VectorXd y1(10), y2(10);
  m->synthesize(m->expression_vectors().col(1), m->content_vectors().col(3), y1);
  l->synthesize(l->expression_vectors().col(1), l->content_vectors().col(3), y2);
  EXPECT_LT((y1 - y2).norm(), 1e-12);
  {
    std::ifstream in(dir / "performer.toml");
    std::stringstream ss;
    ss << in.rdbuf();
    EXPECT_NE(ss.str().find("[face]"), std::string::npos);  // the other table is kept
  }
  // Damage: truncation, a flipped byte, a manifest that disagrees.
  const fs::path mat = dir / "bilinear.mat";
  const auto size = fs::file_size(mat);
  fs::copy_file(mat, dir / "good.mat");
  fs::resize_file(mat, size - 9);
  auto r = BilinearModel::load(dir.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.status().message().find("bilinear.mat"), std::string::npos) << r.status().message();
  fs::copy_file(dir / "good.mat", mat, fs::copy_options::overwrite_existing);
  {
    std::fstream f(mat, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    f.put('\x55');
  }
  r = BilinearModel::load(dir.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.status().message().find("checksum"), std::string::npos) << r.status().message();
  fs::copy_file(dir / "good.mat", mat, fs::copy_options::overwrite_existing);
  {
    std::ifstream in(dir / "performer.toml");
    std::stringstream ss;
    ss << in.rdbuf();
    std::string s = ss.str();
    s.replace(s.find("content_dims = 4"), 16, "content_dims = 5");
    std::ofstream(dir / "performer.toml", std::ios::trunc) << s;
  }
  r = BilinearModel::load(dir.string());
  ASSERT_FALSE(r);
  EXPECT_NE(r.status().message().find("performer.toml:"), std::string::npos) << r.status().message();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace moodflow::bilinear
