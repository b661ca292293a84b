// The head-motion database (see motion.hpp): built from clips of speech with head pose (segmented, mirrored), the
// normalisation statistics the match and the trellis use, the node and transition costs, and the bundle files.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>
#include <queue>

#include "common/bundle_manifest.hpp"
#include "common/matrix_file.hpp"
#include "headmotion/model/motion.hpp"

namespace moodflow::headmotion {

Eigen::MatrixXd resample_rows(const Eigen::MatrixXd& m, int n) {
  Eigen::MatrixXd out(n, m.cols());
  const int k = static_cast<int>(m.rows());
  for (int i = 0; i < n; ++i) {
    const double x = n == 1 || k == 1 ? 0.0 : static_cast<double>(i) * (k - 1) / (n - 1);
    const int a = static_cast<int>(std::floor(x)), b = std::min(a + 1, k - 1);
    out.row(i) = m.row(a) + (x - a) * (m.row(b) - m.row(a));
  }
  return out;
}

Result<MotionDatabase> MotionDatabase::build(const std::vector<MotionClip>& clips, const SegmentOptions& so,
                                             bool mirror) {
  MotionDatabase db;
  db.so_ = so;
  std::vector<Segmentation> segs(clips.size());
  for (int pass = 0; pass < (mirror ? 2 : 1); ++pass) {
    for (std::size_t c = 0; c < clips.size(); ++c) {
      const MotionClip& clip = clips[c];
      if (clip.pose.rows() != static_cast<Eigen::Index>(clip.f0.size()) || clip.pose.cols() != 6) {
        return invalid_argument("head-motion database: clip '" + clip.name +
                                "' needs one 6-value pose per pitch frame");
      }
      if (!clip.pose.allFinite())
        return invalid_argument("head-motion database: clip '" + clip.name + "' has non-finite poses");
      if (pass == 0) db.clips_.push_back(clip.name);
      if (pass == 0) segs[c] = segment_pitch(clean_pitch(clip.f0, so), clip.frame_rate, so);
      const Segmentation& seg = segs[c];
      const int phrase0 = static_cast<int>(db.phrases_.size());
      const int seg0 = static_cast<int>(db.segments_.size());
      for (std::size_t k = 0; k < seg.segments.size(); ++k) {
        const Segment& s = seg.segments[k];
        DbSegment d;
        d.clip = static_cast<int>(c);
        d.mirrored = pass == 1;
        d.phrase = phrase0 + s.phrase;
        d.prosody = s;
        d.motion = clip.pose.middleRows(s.begin, s.length());
        if (d.mirrored) {
          d.motion.col(1) *= -1;  // yaw
          d.motion.col(2) *= -1;  // roll
          d.motion.col(3) *= -1;  // tx
        }
        d.next = k + 1 < seg.segments.size() ? seg0 + static_cast<int>(k) + 1 : -1;
        db.segments_.push_back(std::move(d));
      }
      for (const Phrase& p : seg.phrases)
        db.phrases_.push_back({seg0 + p.first_segment, seg0 + p.last_segment, p.features});
    }
  }
  if (db.segments_.size() < 2)
    return invalid_argument("head-motion database: fewer than 2 segments (no voiced speech?)");
  db.finish_statistics();
  return db;
}

void MotionDatabase::finish_statistics() {
  const int np = static_cast<int>(phrases_.size()), ns = static_cast<int>(segments_.size());
  Eigen::MatrixXd pf(np, phrases_[0].features.size());
  for (int i = 0; i < np; ++i) pf.row(i) = phrases_[static_cast<std::size_t>(i)].features.transpose();
  phrase_mean_ = pf.colwise().mean().transpose();
  phrase_std_ =
      ((pf.rowwise() - phrase_mean_.transpose()).cwiseAbs2().colwise().mean()).cwiseSqrt().transpose().cwiseMax(1e-9);
  Eigen::MatrixXd g(ns, segments_[0].prosody.geometry.size());
  for (int i = 0; i < ns; ++i) g.row(i) = segments_[static_cast<std::size_t>(i)].prosody.geometry.transpose();
  geo_std_ = ((g.rowwise() - g.colwise().mean()).cwiseAbs2().colwise().mean()).cwiseSqrt().transpose().cwiseMax(1e-9);
  // The mean pairwise contour RMS, for normalisation: over a deterministic sample of pairs (about
  // kContourRows × kContourCols of them, evenly strided), enough for a stable mean on a database of any size.
  constexpr int kContourRows = 200, kContourCols = 50;
  double csum = 0;
  int cn = 0;
  for (int i = 0; i < ns; i += std::max(1, ns / kContourRows)) {
    const Eigen::VectorXd& ci = segment(i).prosody.contour;
    for (int j = i + 1; j < ns; j += std::max(1, ns / kContourCols)) {
      csum += std::sqrt((ci - segment(j).prosody.contour).squaredNorm() / static_cast<double>(ci.size()));
      ++cn;
    }
  }
  contour_scale_ = cn ? std::max(1e-9, csum / cn) : 1.0;
  // The boundary terms' averages (position, velocity, acceleration of the rotation angles where segment i ends and
  // segment j starts), over every segment against a strided sample of about kBoundaryCols later ones.
  constexpr int kBoundaryCols = 40;
  double sp = 0, sv = 0, sa = 0;
  int n = 0;
  for (int i = 0; i < ns; ++i) {
    for (int j = i + 1; j < ns; j += std::max(1, ns / kBoundaryCols)) {
      const Eigen::MatrixXd& a = segment(i).motion;
      const Eigen::MatrixXd& b = segment(j).motion;
      if (a.rows() < 3 || b.rows() < 3) continue;
      const Eigen::Index e = a.rows() - 1;
      const Eigen::Vector3d pa = a.row(e).head(3).transpose(), pb = b.row(0).head(3).transpose();
      const Eigen::Vector3d va = (a.row(e) - a.row(e - 1)).head(3).transpose(),
                            vb = (b.row(1) - b.row(0)).head(3).transpose();
      const Eigen::Vector3d aa = (a.row(e) - 2 * a.row(e - 1) + a.row(e - 2)).head(3).transpose();
      const Eigen::Vector3d ab = (b.row(2) - 2 * b.row(1) + b.row(0)).head(3).transpose();
      sp += (pa - pb).squaredNorm();
      sv += (va - vb).squaredNorm();
      sa += (aa - ab).squaredNorm();
      ++n;
    }
  }
  wp_ = n && sp > 0 ? n / sp / 3 : 1;
  wv_ = n && sv > 0 ? n / sv / 3 : 1;
  wa_ = n && sa > 0 ? n / sa / 3 : 1;
  kd_nodes_.clear();
  kd_order_.resize(phrases_.size());
  std::iota(kd_order_.begin(), kd_order_.end(), 0);
  if (!phrases_.empty()) build_kd(0, static_cast<int>(phrases_.size()));
}

int MotionDatabase::build_kd(int begin, int end) {
  constexpr int kLeaf = 8;
  const int id = static_cast<int>(kd_nodes_.size());
  kd_nodes_.push_back({begin, end, -1, -1, -1, 0});
  if (end - begin <= kLeaf) return id;
  // Split at the median of the dimension with the largest normalised spread.
  const Eigen::Index dims = phrase_std_.size();
  int best = 0;
  double spread = -1;
  for (Eigen::Index k = 0; k < dims; ++k) {
    double lo = INFINITY, hi = -INFINITY;
    for (int i = begin; i < end; ++i) {
      const double v = phrases_[static_cast<std::size_t>(kd_order_[static_cast<std::size_t>(i)])].features[k];
      lo = std::min(lo, v), hi = std::max(hi, v);
    }
    if ((hi - lo) / phrase_std_[k] > spread) spread = (hi - lo) / phrase_std_[k], best = static_cast<int>(k);
  }
  if (!(spread > 0)) return id;  // all equal: a leaf
  const int mid = (begin + end) / 2;
  auto key = [&](int p) { return phrases_[static_cast<std::size_t>(p)].features[best]; };
  std::nth_element(kd_order_.begin() + begin, kd_order_.begin() + mid, kd_order_.begin() + end, [&](int a, int b) { return key(a) < key(b); });
  const double split = key(kd_order_[static_cast<std::size_t>(mid)]);
  const int l = build_kd(begin, mid), r = build_kd(mid, end);
  kd_nodes_[static_cast<std::size_t>(id)].dim = best;
  kd_nodes_[static_cast<std::size_t>(id)].split = split;
  kd_nodes_[static_cast<std::size_t>(id)].left = l;
  kd_nodes_[static_cast<std::size_t>(id)].right = r;
  return id;
}

double MotionDatabase::node_cost(const Segment& t, int dbi, const MatchOptions& o) const {
  const Segment& d = segments_[static_cast<std::size_t>(dbi)].prosody;
  const double gd =
      ((t.geometry - d.geometry).cwiseQuotient(geo_std_)).norm() / std::sqrt(static_cast<double>(t.geometry.size()));
  const double pd =
      std::sqrt((t.contour - d.contour).squaredNorm() / static_cast<double>(t.contour.size())) / contour_scale_;
  const double ld = std::abs(d.length() - t.length()) / static_cast<double>(std::max(1, t.length()));
  return o.b * gd + o.c * pd + (1 - o.b - o.c) * ld;
}

double MotionDatabase::transition_cost(int from, int to, const MatchOptions& o) const {
  const DbSegment& a = segments_[static_cast<std::size_t>(from)];
  const DbSegment& b = segments_[static_cast<std::size_t>(to)];
  const double r = a.next == to ? 0.0 : from == to ? 2.0 : 1.0;
  double h = 0;
  if (a.motion.rows() >= 3 && b.motion.rows() >= 3) {
    const Eigen::Index e = a.motion.rows() - 1;
    const Eigen::RowVectorXd dp = (a.motion.row(e) - b.motion.row(0)).head(3);
    const Eigen::RowVectorXd dv =
        ((a.motion.row(e) - a.motion.row(e - 1)) - (b.motion.row(1) - b.motion.row(0))).head(3);
    const Eigen::RowVectorXd da = ((a.motion.row(e) - 2 * a.motion.row(e - 1) + a.motion.row(e - 2)) -
                                   (b.motion.row(2) - 2 * b.motion.row(1) + b.motion.row(0)))
                                      .head(3);
    h = wp_ * dp.squaredNorm() + wv_ * dv.squaredNorm() + wa_ * da.squaredNorm();
  }
  return o.w_h * h + o.w_r * r;
}

std::vector<int> MotionDatabase::top_phrases_by_scan(const Eigen::VectorXd& f, int m) const {
  std::vector<std::pair<double, int>> d;
  for (std::size_t i = 0; i < phrases_.size(); ++i)
    d.emplace_back(((f - phrases_[i].features).cwiseQuotient(phrase_std_)).norm(), static_cast<int>(i));
  std::sort(d.begin(), d.end());
  std::vector<int> out;
  for (int i = 0; i < std::min<int>(m, static_cast<int>(d.size())); ++i)
    out.push_back(d[static_cast<std::size_t>(i)].second);
  return out;
}

std::vector<int> MotionDatabase::top_phrases(const Eigen::VectorXd& f, int m) const {
  if (m <= 0 || kd_nodes_.empty()) return {};
  // The m best (distance, index) pairs so far, the worst on top; a node is visited unless its lower bound is beyond
  // the worst kept (ties kept: a phrase at the same distance with a smaller index must still come in).
  std::priority_queue<std::pair<double, int>> best;
  const auto visit = [&](const auto& self, int id, double bound) -> void {
    if (static_cast<int>(best.size()) == m && bound > best.top().first * (1 + 1e-12)) return;
    const KdNode& n = kd_nodes_[static_cast<std::size_t>(id)];
    if (n.dim < 0) {
      for (int i = n.begin; i < n.end; ++i) {
        const int p = kd_order_[static_cast<std::size_t>(i)];
        const std::pair<double, int> c{((f - phrases_[static_cast<std::size_t>(p)].features).cwiseQuotient(phrase_std_)).norm(), p};
        if (static_cast<int>(best.size()) < m) best.push(c);
        else if (c < best.top()) best.pop(), best.push(c);
      }
      return;
    }
    const double gap = (f[n.dim] - n.split) / phrase_std_[n.dim];
    const int near = gap < 0 ? n.left : n.right, far = gap < 0 ? n.right : n.left;
    self(self, near, bound);
    // The far side is at least |gap| away in this dimension (and at least `bound` overall).
    self(self, far, std::max(bound, std::abs(gap)));
  };
  visit(visit, 0, 0.0);
  std::vector<int> out(best.size());
  for (std::size_t i = best.size(); i-- > 0;) out[i] = best.top().second, best.pop();
  return out;
}

std::size_t MotionDatabase::memory_bytes() const {
  std::size_t b = sizeof(*this);
  for (const auto& s : segments_)
    b += sizeof(DbSegment) + static_cast<std::size_t>(s.motion.size() + s.prosody.geometry.size() + s.prosody.contour.size()) * sizeof(double);
  for (const auto& p : phrases_) b += sizeof(DbPhrase) + static_cast<std::size_t>(p.features.size()) * sizeof(double);
  b += kd_nodes_.size() * sizeof(KdNode) + kd_order_.size() * sizeof(int);
  for (const auto& c : clips_) b += sizeof(std::string) + c.capacity();
  return b;
}

Status MotionDatabase::save(const std::string& bundle_dir) const {
  std::error_code ec;
  std::filesystem::create_directories(bundle_dir, ec);
  const int ns = static_cast<int>(segments_.size()), np = static_cast<int>(phrases_.size());
  int total = 0;
  for (const auto& s : segments_) total += static_cast<int>(s.motion.rows());
  Eigen::MatrixXd motion(total, 6), meta(ns, 9), geo(ns, segments_[0].prosody.geometry.size()),
      con(ns, segments_[0].prosody.contour.size());
  Eigen::MatrixXd pmeta(np, 2), pf(np, phrases_[0].features.size());
  int at = 0;
  for (int i = 0; i < ns; ++i) {
    const DbSegment& s = segments_[static_cast<std::size_t>(i)];
    motion.middleRows(at, s.motion.rows()) = s.motion;
    meta.row(i) << s.clip, s.mirrored ? 1 : 0, s.phrase, s.next, s.prosody.begin, s.prosody.end, s.prosody.voiced_end,
        at, static_cast<double>(s.motion.rows());
    geo.row(i) = s.prosody.geometry.transpose();
    con.row(i) = s.prosody.contour.transpose();
    at += static_cast<int>(s.motion.rows());
  }
  for (int i = 0; i < np; ++i) {
    pmeta.row(i) << phrases_[static_cast<std::size_t>(i)].first, phrases_[static_cast<std::size_t>(i)].last;
    pf.row(i) = phrases_[static_cast<std::size_t>(i)].features.transpose();
  }
  const std::string file = (std::filesystem::path(bundle_dir) / "headmotion.mat").string();
  if (Status st = save_matrices(file, "HEADMOTN", 1,
                                {{"motion", motion},
                                 {"segments", meta},
                                 {"geometry", geo},
                                 {"contours", con},
                                 {"phrases", pmeta},
                                 {"phrase_features", pf}});
      !st.is_ok())
    return st;
  toml::array names;
  for (const auto& c : clips_) names.push_back(c);
  return update_bundle_manifest(bundle_dir, "headmotion",
                                toml::table{{"version", 1},
                                            {"file", "headmotion.mat"},
                                            {"clips", std::move(names)},
                                            {"segments", static_cast<std::int64_t>(ns)},
                                            {"phrases", static_cast<std::int64_t>(np)},
                                            {"max_gap_frames", static_cast<std::int64_t>(so_.max_gap)},
                                            {"breath_frames", static_cast<std::int64_t>(so_.breath)},
                                            {"min_f0", so_.min_f0},
                                            {"max_f0", so_.max_f0}});
}

Result<MotionDatabase> MotionDatabase::load(const std::string& bundle_dir) {
  auto doc = load_bundle_manifest(bundle_dir);
  if (!doc) return doc.status();
  const std::string manifest = (std::filesystem::path(bundle_dir) / kBundleManifest).string();
  const toml::table* t = doc->get_as<toml::table>("headmotion");
  if (t == nullptr)
    return invalid_argument(manifest + ": error: no [headmotion] table: the bundle has no head-motion database");
  const auto* v = t->get_as<std::int64_t>("version");
  if (v == nullptr || v->get() != 1)
    return invalid_argument(manifest_position(manifest, t) + ": error: [headmotion] version must be 1");
  const std::string file = (std::filesystem::path(bundle_dir) / "headmotion.mat").string();
  auto f = load_matrices(file, "HEADMOTN", 1);
  if (!f) return f.status();
  const Eigen::MatrixXd *motion = f->find("motion"), *meta = f->find("segments"), *geo = f->find("geometry"),
                        *con = f->find("contours"), *pm = f->find("phrases"), *pf = f->find("phrase_features");
  if (!motion || !meta || !geo || !con || !pm || !pf || meta->cols() != 9 || geo->rows() != meta->rows() ||
      con->rows() != meta->rows() || pf->rows() != pm->rows() || motion->cols() != 6) {
    return data_loss("model file '" + file + "': missing or mismatched matrices");
  }
  MotionDatabase db;
  if (const auto* c = t->get_as<toml::array>("clips"))
    for (const auto& n : *c) db.clips_.push_back(n.value<std::string>().value_or(""));
  db.so_.max_gap = static_cast<int>(
      t->get_as<std::int64_t>("max_gap_frames") ? t->get_as<std::int64_t>("max_gap_frames")->get() : db.so_.max_gap);
  db.so_.breath = static_cast<int>(
      t->get_as<std::int64_t>("breath_frames") ? t->get_as<std::int64_t>("breath_frames")->get() : db.so_.breath);
  for (Eigen::Index i = 0; i < meta->rows(); ++i) {
    const Eigen::RowVectorXd m = meta->row(i);
    DbSegment s;
    s.clip = static_cast<int>(m[0]);
    s.mirrored = m[1] != 0;
    s.phrase = static_cast<int>(m[2]);
    s.next = static_cast<int>(m[3]);
    s.prosody.begin = static_cast<int>(m[4]);
    s.prosody.end = static_cast<int>(m[5]);
    s.prosody.voiced_end = static_cast<int>(m[6]);
    const auto off = static_cast<Eigen::Index>(m[7]), len = static_cast<Eigen::Index>(m[8]);
    if (off < 0 || len < 1 || off + len > motion->rows() || len != s.prosody.end - s.prosody.begin) {
      return data_loss("model file '" + file + "': segment " + std::to_string(i) + " points outside the motion table");
    }
    s.motion = motion->middleRows(off, len);
    s.prosody.geometry = geo->row(i).transpose();
    s.prosody.contour = con->row(i).transpose();
    db.segments_.push_back(std::move(s));
  }
  for (Eigen::Index i = 0; i < pm->rows(); ++i)
    db.phrases_.push_back({static_cast<int>((*pm)(i, 0)), static_cast<int>((*pm)(i, 1)), pf->row(i).transpose()});
  if (db.segments_.size() < 2) return data_loss("model file '" + file + "': fewer than 2 segments");
  // Phrases with the 7 features segment_pitch gives (prosody.hpp): the match indexes them by position.
  if (db.phrases_.empty() || pf->cols() != 7) return data_loss("model file '" + file + "': no phrases, or phrase features not 7 wide");
  db.finish_statistics();
  return db;
}

}  // namespace moodflow::headmotion
