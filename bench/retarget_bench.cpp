// Retargeting on real clips (paper §4): incremental (warm-started) vs cold NNLS vs SciPy's scipy.optimize.nnls on
// identical problems, side by side in one run, and the whole per-frame retarget + blend. What each clock includes:
// moodflow's Gram-form rows solve from G = BᵀB and the right-hand side Bᵀx formed before the clock (as nnls_retarget
// has G at open and forms its right-hand side from precomputed projections); moodflow's "from (A, y)" row forms
// AᵀA and Aᵀy inside the clock, builds the solver and solves from zero: the same work as one SciPy call, which gets
// (A, y) and pays its Python call and argument checks inside its clock (a no-op Python call on the same (A, y),
// timed the same way, is reported beside it).
//
//   bench_retarget OUT_DIR
//
// Needs ../shared/data (CREMA-D actor 1001: neutral, happy, angry; 20 keyshapes each, ARKit's 52 channels).
// Problems: every tracked frame's synthesised shape for each expression, in clip order (what nnls_retarget solves).
// SciPy is timed by tests/retarget/scipy_nnls.py-style code run here through /usr/bin/python3 on the same problems
// (its per-problem time excludes Python start-up and parsing). Writes OUT_DIR/retarget.md.
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <fstream>

#include "../tests/retarget/retarget_data.hpp"
#include "moodflow/testing/harness.hpp"
#include "retarget/model/retargeter.hpp"

using namespace moodflow;

namespace {
double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}
using Clock = std::chrono::steady_clock;
double us_since(Clock::time_point t0) { return std::chrono::duration<double, std::micro>(Clock::now() - t0).count(); }
}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  if (!fs::exists(shared_data() / "crema-d/actor1001/video")) {
    std::fprintf(stderr, "needs ../shared/data (CREMA-D actor 1001): not present\n");
    return 0;
  }
  const fs::path out = argv[1];
  fs::create_directories(out);
  std::vector<Clip> clips = crema3();
  Performer p = build(clips);
  const auto& rig = Rig::arkit();
  auto r = retarget::Retargeter::create(p.t.face, p.t.model, p.keyshapes, p.keymorphs, rig);
  if (!r) {
    std::fprintf(stderr, "%s\n", r.status().message().c_str());
    return 1;
  }
  // The content vectors of every frame, in order (factored once).
  std::vector<Eigen::VectorXd> cs, alphas;
  for (const Clip& c : clips) {
    bilinear::Factorizer f(p.t.model, {});
    for (const TrackedFrame& fr : c.frames) {
      if (!f.solve(fr.y).is_ok()) return 1;
      cs.push_back(f.result().c);
      alphas.push_back(f.result().alpha);
    }
  }
  // Whole retarget + blend per frame, warm.
  Eigen::VectorXd h(rig.size());
  std::vector<double> whole, warm_nnls, cold_nnls;
  for (int rep = 0; rep < 30; ++rep) {
    for (std::size_t i = 0; i < cs.size(); ++i) {
      const auto t0 = Clock::now();
      if (!(*r)->solve(cs[i]).is_ok()) return 1;
      (*r)->blend(alphas[i], h);
      whole.push_back(us_since(t0));
    }
  }
  // NNLS alone on identical problems: the right-hand sides nnls_retarget forms, solved warm (previous frame) and cold.
  std::vector<std::vector<Eigen::VectorXd>> shapes(3);
  for (const auto& c : cs) {
    if (!(*r)->solve(c).is_ok()) return 1;
    for (int s = 0; s < 3; ++s) shapes[static_cast<std::size_t>(s)].push_back((*r)->shape(s));
  }
  double warm_iter = 0, cold_iter = 0;
  std::vector<double> from_ay;
  volatile double sink = 0;
  for (int s = 0; s < 3; ++s) {
    const Eigen::MatrixXd b = p.keyshapes[static_cast<std::size_t>(s)].basis();
    Nnls nnls(b.transpose() * b);
    std::vector<Eigen::VectorXd> rhs;
    for (const auto& x : shapes[static_cast<std::size_t>(s)]) rhs.push_back(b.transpose() * x);
    for (int rep = 0; rep < 30; ++rep) {
      Eigen::VectorXd w = Eigen::VectorXd::Zero(b.cols());
      for (const auto& q : rhs) {
        auto t0 = Clock::now();
        warm_iter += nnls.solve(q, w).iterations;
        warm_nnls.push_back(us_since(t0));
        Eigen::VectorXd z = Eigen::VectorXd::Zero(b.cols());
        t0 = Clock::now();
        cold_iter += nnls.solve(q, z).iterations;
        cold_nnls.push_back(us_since(t0));
      }
      // From (A, y), as SciPy is given it: the Gram matrix, the right-hand side, the solver, a cold solve.
      for (const auto& x : shapes[static_cast<std::size_t>(s)]) {
        const auto t0 = Clock::now();
        const Eigen::MatrixXd g = b.transpose() * b;
        Nnls solver(g);
        const Eigen::VectorXd q = b.transpose() * x;
        Eigen::VectorXd z = Eigen::VectorXd::Zero(b.cols());
        solver.solve(q, z);
        from_ay.push_back(us_since(t0));
        sink = sink + z.sum();
      }
    }
  }
  // SciPy on the same problems (A = keyshapes, y = shape), timed inside Python.
  const fs::path in = fs::temp_directory_path() / ("moodflow_bench_nnls_" + std::to_string(::getpid()));
  {
    std::ofstream f(in);
    f.precision(17);
    std::size_t count = 0;
    for (int s = 0; s < 3; ++s) count += shapes[static_cast<std::size_t>(s)].size();
    const Eigen::MatrixXd b0 = p.keyshapes[0].basis();
    f << b0.rows() << " " << b0.cols() << " " << count << "\n";
    for (int s = 0; s < 3; ++s) {
      const Eigen::MatrixXd b = p.keyshapes[static_cast<std::size_t>(s)].basis();
      for (const auto& x : shapes[static_cast<std::size_t>(s)]) {
        for (Eigen::Index i = 0; i < b.rows(); ++i)
          for (Eigen::Index j = 0; j < b.cols(); ++j) f << b(i, j) << " ";
        for (Eigen::Index i = 0; i < x.size(); ++i) f << x[i] << " ";
        f << "\n";
      }
    }
  }
  const std::string py = R"(
import sys, time
import numpy as np
from scipy.optimize import nnls
with open(sys.argv[1]) as f:
    m, n, count = (int(v) for v in f.readline().split())
    data = np.array(f.read().split(), dtype=float)
probs = []
at = 0
for _ in range(count):
    a = data[at:at + m * n].reshape(m, n); at += m * n
    y = data[at:at + m]; at += m
    probs.append((a, y))
def noop(a, y):
    return None
times, floor = [], []
for rep in range(5):
    for a, y in probs:
        t0 = time.perf_counter(); nnls(a, y); times.append((time.perf_counter() - t0) * 1e6)
        t0 = time.perf_counter(); noop(a, y); floor.append((time.perf_counter() - t0) * 1e6)
times.sort(); floor.sort()
print(times[len(times) // 2], times[int(len(times) * 0.99)], floor[len(floor) // 2])
)";
  const fs::path script = fs::temp_directory_path() / ("moodflow_bench_nnls_" + std::to_string(::getpid()) + ".py");
  std::ofstream(script) << py;
  double sp50 = 0, sp99 = 0, sp_floor = 0;
  if (FILE* pipe = ::popen(("/usr/bin/python3 " + script.string() + " " + in.string()).c_str(), "r")) {
    if (std::fscanf(pipe, "%lf %lf %lf", &sp50, &sp99, &sp_floor) != 3) sp50 = sp99 = sp_floor = 0;
    ::pclose(pipe);
  }
  fs::remove(in);
  fs::remove(script);
  const double w50 = quantile(warm_nnls, 0.5), c50 = quantile(cold_nnls, 0.5), a50 = quantile(from_ay, 0.5);
  std::string md = fmt::format(
      "Problems: CREMA-D 1001, neutral/happy/angry, {} frames × 3 expressions, 136 × 20 keyshape bases (the shapes "
      "nnls_retarget solves per frame).\n\n"
      "| NNLS | inside the clock | p50 µs | p99 µs | set changes per solve | vs incremental | SciPy vs this |\n"
      "|---|---|---|---|---|---|---|\n"
      "| incremental (warm start, Gram form) | the solve from G = BᵀB and Bᵀx, both formed before | {:.2f} | {:.2f} | {:.2f} | 1× | {:.1f}× |\n"
      "| cold (same solver, from zero) | as above, from zero | {:.2f} | {:.2f} | {:.2f} | {:.1f}× slower | {:.1f}× |\n"
      "| moodflow from (A, y), cold | AᵀA, Aᵀy, the solver's set-up, the solve from zero: one SciPy call's work | {:.2f} | {:.2f} | — | {:.1f}× slower | {:.1f}× |\n"
      "| SciPy `scipy.optimize.nnls` (A, y) | the call from Python (with its argument checks) | {:.2f} | {:.2f} | — | {:.1f}× slower | 1× |\n\n"
      "A no-op Python function called on the same (A, y), timed the same way: p50 {:.2f} µs (the interpreter's share "
      "of SciPy's clock).\n\n"
      "Whole retarget + blend per frame (3 expressions × 20 keyshapes × 52 ARKit channels: synthesis of each "
      "expression's shape, 3 NNLS, Eq. 9), {} calls: p50 {:.2f} µs, p99 {:.2f} µs.\n",
      cs.size(), w50, quantile(warm_nnls, 0.99), warm_iter / static_cast<double>(warm_nnls.size()), sp50 / w50, c50,
      quantile(cold_nnls, 0.99), cold_iter / static_cast<double>(cold_nnls.size()), c50 / w50, sp50 / c50, a50,
      quantile(from_ay, 0.99), a50 / w50, sp50 / a50, sp50, sp99, sp50 / w50, sp_floor, whole.size(), quantile(whole, 0.5),
      quantile(whole, 0.99));
  std::ofstream(out / "retarget.md") << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
