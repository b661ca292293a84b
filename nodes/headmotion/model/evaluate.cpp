// The pooled, held-out head-motion evaluation with bootstrap intervals (see evaluate.hpp).
#include "headmotion/model/evaluate.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <map>
#include <numeric>
#include <random>
#include <set>

namespace moodflow::headmotion {
namespace {

constexpr int kX = 4, kY = 3;
using MatX = Eigen::Matrix<double, kX, kX>;
using MatY = Eigen::Matrix<double, kY, kY>;
using MatXY = Eigen::Matrix<double, kX, kY>;

// The first canonical correlation from covariances (a ridge of 1e-9 keeps constant columns solvable).
double cca_of(const Eigen::MatrixXd& sxx0, const Eigen::MatrixXd& syy0, const Eigen::MatrixXd& sxy) {
  const Eigen::MatrixXd sxx = sxx0 + 1e-9 * Eigen::MatrixXd::Identity(sxx0.rows(), sxx0.cols());
  const Eigen::MatrixXd syy = syy0 + 1e-9 * Eigen::MatrixXd::Identity(syy0.rows(), syy0.cols());
  const Eigen::MatrixXd m = sxx.llt().solve(sxy) * syy.llt().solve(sxy.transpose());
  return std::sqrt(std::max(0.0, m.eigenvalues().real().maxCoeff()));
}

// Sums over a block of frames: enough to recover covariances of any union of blocks.
struct Sums {
  double n = 0;
  Eigen::Matrix<double, kX, 1> sx = Eigen::Matrix<double, kX, 1>::Zero();
  Eigen::Matrix<double, kY, 1> sy = Eigen::Matrix<double, kY, 1>::Zero();
  MatX xx = MatX::Zero();
  MatY yy = MatY::Zero();
  MatXY xy = MatXY::Zero();
  void add(const Sums& o) {
    n += o.n, sx += o.sx, sy += o.sy, xx += o.xx, yy += o.yy, xy += o.xy;
  }
  double cca() const {
    if (n < 3) return 0;
    const MatX cx = (xx - sx * sx.transpose() / n) / (n - 1);
    const MatY cy = (yy - sy * sy.transpose() / n) / (n - 1);
    const MatXY cxy = (xy - sx * sy.transpose() / n) / (n - 1);
    return cca_of(cx, cy, cxy);
  }
};

Sums sums_of(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, Eigen::Index begin, Eigen::Index end) {
  Sums s;
  for (Eigen::Index r = begin; r < end; ++r) {
    const Eigen::Matrix<double, kX, 1> a = x.row(r).transpose();
    const Eigen::Matrix<double, kY, 1> b = y.row(r).transpose();
    s.n += 1, s.sx += a, s.sy += b, s.xx += a * a.transpose(), s.yy += b * b.transpose(), s.xy += a * b.transpose();
  }
  return s;
}

double mean_accel(const Eigen::MatrixXd& rot) {
  double a = 0;
  for (Eigen::Index i = 2; i < rot.rows(); ++i) a += (rot.row(i) - 2 * rot.row(i - 1) + rot.row(i - 2)).norm();
  return a;
}

Eigen::MatrixXd centred(const Eigen::MatrixXd& m) { return m.rowwise() - m.colwise().mean(); }

// The variants of one test piece, as rotation rows (frames from the second).
enum Variant { kReal, kOurs, kPaper, kRandom0 };

struct PieceResult {
  std::string speaker;
  Eigen::MatrixXd x;                  // prosody rows, centred
  std::vector<Eigen::MatrixXd> y;     // real, ours, paper, random draws…, chance shifts… (centred)
  int random_draws = 0, shifts = 0;
  double frame_rate = 100;
  double accel[4] = {0, 0, 0, 0};     // real, ours, paper, random (first draw), summed over frames
  double accel_frames = 0;
};

constexpr int kFigures = 10;

// The 95% percentile interval of the resamples, shifted by their median bias: a resample repeats blocks, which
// raises a canonical correlation (a maximum over directions) above the estimate — for a weak one nearly every
// resample is above it, and the plain percentile interval would not hold the estimate at all. The shift takes the
// resamples' spread around their median as the estimate's spread around the truth.
Interval shifted_percentile(std::vector<double>& v, double estimate) {
  Interval i{estimate, estimate, estimate};
  if (v.empty()) return i;
  std::sort(v.begin(), v.end());
  const double n = static_cast<double>(v.size() - 1);
  auto at = [&](double p) { return v[static_cast<std::size_t>(std::lround(p * n))]; };
  const double bias = at(0.5) - estimate;
  i.low = at(0.025) - bias;
  i.high = at(0.975) - bias;
  return i;
}

std::vector<double> intensity_slice(const std::vector<double>& v, int b, int e) { return {v.begin() + b, v.begin() + e}; }

}  // namespace

double first_canonical_correlation(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
  const Eigen::MatrixXd xc = x.rowwise() - x.colwise().mean(), yc = y.rowwise() - y.colwise().mean();
  const double n = static_cast<double>(x.rows() - 1);
  return cca_of(xc.transpose() * xc / n, yc.transpose() * yc / n, xc.transpose() * yc / n);
}

Eigen::MatrixXd prosody_rows(const std::vector<double>& f0, const std::vector<double>& intensity) {
  const int n = static_cast<int>(f0.size());
  Eigen::MatrixXd x(std::max(0, n - 1), 4);
  double hold = 0, last = 0;
  for (int i = 0; i < n; ++i) {
    if (f0[static_cast<std::size_t>(i)] > 0) hold = semitones(f0[static_cast<std::size_t>(i)]);
    if (i > 0) {
      x.row(i - 1) << hold, intensity[static_cast<std::size_t>(i)], hold - last,
          intensity[static_cast<std::size_t>(i)] - intensity[static_cast<std::size_t>(i - 1)];
    }
    last = hold;
  }
  return x;
}

Eigen::MatrixXd rotation_rows(const Eigen::MatrixXd& pose) { return pose.bottomRows(pose.rows() - 1).leftCols(3); }

std::vector<SpeakerClip> cut_into_pieces(const SpeakerClip& c, const EvaluationOptions& o) {
  const MotionClip& m = c.clip.clip;
  const double rate = m.frame_rate;
  const int n = static_cast<int>(m.f0.size());
  const double length_s = n / rate;
  if (!(o.max_piece_s > 0) || length_s <= o.max_piece_s) return {c};
  const int count = static_cast<int>(std::ceil(length_s / o.max_piece_s));
  if (length_s / count < o.min_piece_s) return {c};
  // Cuts: in the longest unvoiced run within ±2 s of each target, at its middle.
  std::vector<int> cuts{0};
  for (int k = 1; k < count; ++k) {
    const int target = static_cast<int>(std::lround(k * n / static_cast<double>(count)));
    const int lo = std::max(cuts.back() + 1, target - static_cast<int>(2 * rate)), hi = std::min(n - 1, target + static_cast<int>(2 * rate));
    int best = target, best_len = -1;
    for (int i = lo; i < hi;) {
      if (m.f0[static_cast<std::size_t>(i)] > 0) {
        ++i;
        continue;
      }
      int j = i;
      while (j < hi && m.f0[static_cast<std::size_t>(j)] <= 0) ++j;
      if (j - i > best_len) best_len = j - i, best = (i + j) / 2;
      i = j;
    }
    cuts.push_back(std::max(best, cuts.back() + 1));  // never before the previous cut
  }
  cuts.push_back(n);
  std::vector<SpeakerClip> out;
  for (int k = 0; k < count; ++k) {
    const int b = cuts[static_cast<std::size_t>(k)], e = cuts[static_cast<std::size_t>(k) + 1];
    SpeakerClip p;
    p.speaker = c.speaker;
    p.clip.clip.name = fmt::format("{}#{}", m.name, k + 1);
    p.clip.clip.frame_rate = rate;
    p.clip.clip.f0.assign(m.f0.begin() + b, m.f0.begin() + e);
    p.clip.clip.pose = m.pose.middleRows(b, e - b);
    p.clip.intensity = intensity_slice(c.clip.intensity, b, e);
    out.push_back(std::move(p));
  }
  return out;
}

Result<Evaluation> evaluate_head_motion(const std::vector<SpeakerClip>& pieces, const std::string& scheme, const EvaluationOptions& o) {
  if (scheme != "within" && scheme != "across") return invalid_argument("evaluation scheme '" + scheme + "': expected within or across");
  Evaluation ev;
  ev.scheme = scheme;
  std::map<std::string, int> per_speaker;
  for (const auto& p : pieces) ++per_speaker[p.speaker];
  std::mt19937 rng(o.seed);
  std::vector<PieceResult> results;
  BlendOptions paper = o.blend;
  paper.natural_within = 0;
  paper.settle_s = 0;
  for (std::size_t t = 0; t < pieces.size(); ++t) {
    const SpeakerClip& test = pieces[t];
    std::vector<MotionClip> others;
    for (std::size_t i = 0; i < pieces.size(); ++i) {
      if (i == t) continue;
      const bool same = pieces[i].speaker == test.speaker;
      if ((scheme == "within") == same) others.push_back(pieces[i].clip.clip);
    }
    if (others.empty()) {
      const std::string why = fmt::format("{}: {}", test.speaker, scheme == "within" ? "one piece only, no piece to build its database from" : "no other speaker");
      if (std::find(ev.skipped.begin(), ev.skipped.end(), why) == ev.skipped.end()) ev.skipped.push_back(why);
      continue;
    }
    auto db = MotionDatabase::build(others);
    if (!db) {
      ev.skipped.push_back(fmt::format("{}: no database from the other pieces ({})", test.clip.clip.name, db.status().message()));
      continue;
    }
    const MotionClip& clip = test.clip.clip;
    const Segmentation seg = segment_pitch(clean_pitch(clip.f0), clip.frame_rate);
    if (seg.segments.empty()) continue;
    std::vector<int> chosen;
    for (std::size_t p = 0; p < seg.phrases.size(); ++p) {
      const auto stages = build_trellis(*db, seg, static_cast<int>(p), o.match);
      const DecodedPath v = viterbi(*db, stages, o.match);
      chosen.insert(chosen.end(), v.db.begin(), v.db.end());
    }
    PieceResult r;
    r.speaker = test.speaker;
    r.frame_rate = clip.frame_rate;
    r.x = centred(prosody_rows(clip.f0, test.clip.intensity));
    const Eigen::MatrixXd real = rotation_rows(clip.pose);
    const Eigen::MatrixXd ours = rotation_rows(blend_motion(*db, seg, chosen, o.blend));
    const Eigen::MatrixXd as_paper = rotation_rows(blend_motion(*db, seg, chosen, paper));
    r.y = {centred(real), centred(ours), centred(as_paper)};
    std::uniform_int_distribution<int> any(0, static_cast<int>(db->segments().size()) - 1);
    Eigen::MatrixXd first_random;
    for (int d = 0; d < o.random_draws; ++d) {
      std::vector<int> random;
      for (std::size_t s = 0; s < seg.segments.size(); ++s) random.push_back(any(rng));
      const Eigen::MatrixXd m = rotation_rows(blend_motion(*db, seg, random, o.blend));
      if (d == 0) first_random = m;
      r.y.push_back(centred(m));
    }
    r.random_draws = o.random_draws;
    const Eigen::Index n = real.rows();
    for (double f = 0.25; f < 0.76; f += 0.1) {
      const auto k = static_cast<Eigen::Index>(f * static_cast<double>(n));
      Eigen::MatrixXd s(n, 3);
      s.topRows(n - k) = real.bottomRows(n - k);
      s.bottomRows(k) = real.topRows(k);
      r.y.push_back(centred(s));
      ++r.shifts;
    }
    r.accel[0] = mean_accel(real), r.accel[1] = mean_accel(ours), r.accel[2] = mean_accel(as_paper);
    r.accel[3] = o.random_draws > 0 ? mean_accel(first_random) : 0;
    results.push_back(std::move(r));
  }
  if (results.empty()) return invalid_argument("no piece could be evaluated with scheme " + scheme);

  // Rows: all pieces, then each speaker's.
  std::vector<std::string> labels{"all"};
  for (const auto& kv : per_speaker) {
    const std::string& s = kv.first;  // (not a structured binding: clang 14 cannot capture one)
    if (std::any_of(results.begin(), results.end(), [&](const PieceResult& r) { return r.speaker == s; })) labels.push_back(s);
  }
  const int nv = static_cast<int>(results[0].y.size());
  const int draws = results[0].random_draws, shifts = results[0].shifts;
  for (const std::string& label : labels) {
    // Blocks of block_s within each piece, the sums of every variant per block.
    std::vector<std::vector<Sums>> blocks;  // block × variant
    EvaluationRow row;
    row.label = label;
    double acc[4] = {0, 0, 0, 0};
    for (const auto& r : results) {
      if (label != "all" && r.speaker != label) continue;
      ++row.pieces;
      row.frames += static_cast<int>(r.x.rows());
      for (int k = 0; k < 4; ++k) acc[k] += r.accel[k];
      const auto len = std::max<Eigen::Index>(10, static_cast<Eigen::Index>(o.block_s * r.frame_rate));
      for (Eigen::Index b = 0; b < r.x.rows(); b += len) {
        Eigen::Index e = std::min(r.x.rows(), b + len);
        if (r.x.rows() - e < len / 2) e = r.x.rows();  // a short tail joins the last block
        std::vector<Sums> bs;
        for (int v = 0; v < nv; ++v) bs.push_back(sums_of(r.x, r.y[static_cast<std::size_t>(v)], b, e));
        blocks.push_back(std::move(bs));
        if (e == r.x.rows()) break;
      }
    }
    const double real_accel = acc[0] > 0 ? acc[0] : std::nan("");  // a still real head: no ratio
    row.accel_ours = acc[1] / real_accel, row.accel_paper = acc[2] / real_accel, row.accel_random = acc[3] / real_accel;
    // Per resample: the nine figures.
    auto figures = [&](const std::vector<int>& pick) {
      std::vector<Sums> tot(static_cast<std::size_t>(nv));
      for (int b : pick)
        for (int v = 0; v < nv; ++v) tot[static_cast<std::size_t>(v)].add(blocks[static_cast<std::size_t>(b)][static_cast<std::size_t>(v)]);
      std::array<double, kFigures> f{};
      f[0] = tot[kReal].cca(), f[1] = tot[kOurs].cca(), f[2] = tot[kPaper].cca();
      double rnd = 0, ch = 0;
      for (int d = 0; d < draws; ++d) rnd += tot[static_cast<std::size_t>(kRandom0 + d)].cca() / std::max(1, draws);
      for (int s = 0; s < shifts; ++s) ch += tot[static_cast<std::size_t>(kRandom0 + draws + s)].cca() / std::max(1, shifts);
      f[3] = rnd, f[4] = ch;
      f[5] = f[1] - f[4], f[6] = f[1] - f[3], f[7] = f[1] - f[2], f[8] = f[0] - f[1], f[9] = f[0] - f[4];
      return f;
    };
    std::vector<int> all(blocks.size());
    std::iota(all.begin(), all.end(), 0);
    const auto est = figures(all);
    std::vector<std::vector<double>> boot(kFigures);
    std::mt19937 brng(o.seed + 7919);
    std::uniform_int_distribution<int> pick_block(0, static_cast<int>(blocks.size()) - 1);
    std::vector<int> pick(blocks.size());
    for (int b = 0; b < o.resamples; ++b) {
      for (auto& p : pick) p = pick_block(brng);
      const auto f = figures(pick);
      for (int k = 0; k < kFigures; ++k) boot[static_cast<std::size_t>(k)].push_back(f[static_cast<std::size_t>(k)]);
    }
    Interval* out[kFigures] = {&row.real, &row.ours, &row.paper, &row.random, &row.chance, &row.ours_minus_chance,
                               &row.ours_minus_random, &row.ours_minus_paper, &row.real_minus_ours, &row.real_minus_chance};
    for (int k = 0; k < kFigures; ++k) *out[k] = shifted_percentile(boot[static_cast<std::size_t>(k)], est[static_cast<std::size_t>(k)]);
    ev.rows.push_back(row);
  }
  return ev;
}

std::string evaluation_markdown(const Evaluation& e) {
  auto iv = [](const Interval& i) { return fmt::format("{:.3f} [{:.3f}, {:.3f}]", i.value, i.low, i.high); };
  auto diff = [&](const Interval& i) { return fmt::format("{:+.3f} [{:+.3f}, {:+.3f}]{}", i.value, i.low, i.high, i.low > 0 ? " ✓" : i.high < 0 ? " ✗" : ""); };
  std::string s = fmt::format("scheme: {} ({})\n\n", e.scheme, e.scheme == "within" ? "leave one piece out, database from the same speaker" : "leave one speaker out");
  s += "| rows | pieces | frames | CCA real | ours | paper's blending | random | chance | real − chance | ours − chance | ours − random | ours − paper's | real − ours | accel ours / real |\n";
  s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : e.rows)
    s += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2f} |\n", r.label == "all" ? "**all pooled**" : r.label, r.pieces, r.frames, iv(r.real),
                     iv(r.ours), iv(r.paper), iv(r.random), iv(r.chance), diff(r.real_minus_chance), diff(r.ours_minus_chance), diff(r.ours_minus_random), diff(r.ours_minus_paper),
                     diff(r.real_minus_ours), r.accel_ours);
  for (const auto& k : e.skipped) s += fmt::format("\nno fold: {}", k);
  if (!e.skipped.empty()) s += "\n";
  return s;
}

}  // namespace moodflow::headmotion
