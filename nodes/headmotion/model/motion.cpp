// Head-motion database, matching, trellis, decoders, blending (see motion.hpp).
#include "headmotion/model/motion.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numeric>

#include "common/bundle_manifest.hpp"
#include "common/matrix_file.hpp"

namespace moodflow::headmotion {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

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

Result<MotionDatabase> MotionDatabase::build(const std::vector<MotionClip>& clips, const SegmentOptions& so, bool mirror) {
  MotionDatabase db;
  db.so_ = so;
  for (int pass = 0; pass < (mirror ? 2 : 1); ++pass) {
    for (std::size_t c = 0; c < clips.size(); ++c) {
      const MotionClip& clip = clips[c];
      if (clip.pose.rows() != static_cast<Eigen::Index>(clip.f0.size()) || clip.pose.cols() != 6) {
        return invalid_argument("head-motion database: clip '" + clip.name + "' needs one 6-value pose per pitch frame");
      }
      if (!clip.pose.allFinite()) return invalid_argument("head-motion database: clip '" + clip.name + "' has non-finite poses");
      if (pass == 0) db.clips_.push_back(clip.name);
      const Segmentation seg = segment_pitch(clean_pitch(clip.f0, so), clip.frame_rate, so);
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
      for (const Phrase& p : seg.phrases) db.phrases_.push_back({seg0 + p.first_segment, seg0 + p.last_segment, p.features});
    }
  }
  if (db.segments_.size() < 2) return invalid_argument("head-motion database: fewer than 2 segments (no voiced speech?)");
  db.finish_statistics();
  return db;
}

void MotionDatabase::finish_statistics() {
  const int np = static_cast<int>(phrases_.size()), ns = static_cast<int>(segments_.size());
  Eigen::MatrixXd pf(np, phrases_[0].features.size());
  for (int i = 0; i < np; ++i) pf.row(i) = phrases_[static_cast<std::size_t>(i)].features.transpose();
  phrase_mean_ = pf.colwise().mean().transpose();
  phrase_std_ = ((pf.rowwise() - phrase_mean_.transpose()).cwiseAbs2().colwise().mean()).cwiseSqrt().transpose().cwiseMax(1e-9);
  Eigen::MatrixXd g(ns, segments_[0].prosody.geometry.size());
  for (int i = 0; i < ns; ++i) g.row(i) = segments_[static_cast<std::size_t>(i)].prosody.geometry.transpose();
  geo_std_ = ((g.rowwise() - g.colwise().mean()).cwiseAbs2().colwise().mean()).cwiseSqrt().transpose().cwiseMax(1e-9);
  // Mean pairwise contour RMS (over a deterministic sample of pairs) and the boundary-term averages (over
  // consecutive pairs), for normalisation.
  double csum = 0;
  int cn = 0;
  for (int i = 0; i < ns; i += std::max(1, ns / 200)) {
    for (int j = i + 1; j < ns; j += std::max(1, ns / 50)) {
      csum += std::sqrt((segments_[static_cast<std::size_t>(i)].prosody.contour - segments_[static_cast<std::size_t>(j)].prosody.contour).squaredNorm() /
                        static_cast<double>(segments_[static_cast<std::size_t>(i)].prosody.contour.size()));
      ++cn;
    }
  }
  contour_scale_ = cn ? std::max(1e-9, csum / cn) : 1.0;
  double sp = 0, sv = 0, sa = 0;
  int n = 0;
  for (int i = 0; i < ns; ++i) {
    for (int j = i + 1; j < ns; j += std::max(1, ns / 40)) {
      const Eigen::MatrixXd& a = segments_[static_cast<std::size_t>(i)].motion;
      const Eigen::MatrixXd& b = segments_[static_cast<std::size_t>(j)].motion;
      if (a.rows() < 3 || b.rows() < 3) continue;
      const Eigen::Index e = a.rows() - 1;
      const Eigen::Vector3d pa = a.row(e).head(3).transpose(), pb = b.row(0).head(3).transpose();
      const Eigen::Vector3d va = (a.row(e) - a.row(e - 1)).head(3).transpose(), vb = (b.row(1) - b.row(0)).head(3).transpose();
      const Eigen::Vector3d aa = (a.row(e) - 2 * a.row(e - 1) + a.row(e - 2)).head(3).transpose();
      const Eigen::Vector3d ab = (b.row(2) - 2 * b.row(1) + b.row(0)).head(3).transpose();
      sp += (pa - pb).squaredNorm(), sv += (va - vb).squaredNorm(), sa += (aa - ab).squaredNorm();
      ++n;
    }
  }
  wp_ = n && sp > 0 ? n / sp / 3 : 1;
  wv_ = n && sv > 0 ? n / sv / 3 : 1;
  wa_ = n && sa > 0 ? n / sa / 3 : 1;
}

double MotionDatabase::node_cost(const Segment& t, int dbi, const MatchOptions& o) const {
  const Segment& d = segments_[static_cast<std::size_t>(dbi)].prosody;
  const double gd = ((t.geometry - d.geometry).cwiseQuotient(geo_std_)).norm() / std::sqrt(static_cast<double>(t.geometry.size()));
  const double pd = std::sqrt((t.contour - d.contour).squaredNorm() / static_cast<double>(t.contour.size())) / contour_scale_;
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
    const Eigen::RowVectorXd dv = ((a.motion.row(e) - a.motion.row(e - 1)) - (b.motion.row(1) - b.motion.row(0))).head(3);
    const Eigen::RowVectorXd da = ((a.motion.row(e) - 2 * a.motion.row(e - 1) + a.motion.row(e - 2)) -
                                   (b.motion.row(2) - 2 * b.motion.row(1) + b.motion.row(0))).head(3);
    h = wp_ * dp.squaredNorm() + wv_ * dv.squaredNorm() + wa_ * da.squaredNorm();
  }
  return o.w_h * h + o.w_r * r;
}

std::vector<int> MotionDatabase::top_phrases(const Eigen::VectorXd& f, int m) const {
  std::vector<std::pair<double, int>> d;
  for (std::size_t i = 0; i < phrases_.size(); ++i) d.emplace_back(((f - phrases_[i].features).cwiseQuotient(phrase_std_)).norm(), static_cast<int>(i));
  std::sort(d.begin(), d.end());
  std::vector<int> out;
  for (int i = 0; i < std::min<int>(m, static_cast<int>(d.size())); ++i) out.push_back(d[static_cast<std::size_t>(i)].second);
  return out;
}

namespace {

// The candidate pool of stage 1: every segment of the top M database phrases.
std::vector<int> phrase_pool(const MotionDatabase& db, const Eigen::VectorXd& phrase_features, const MatchOptions& o) {
  std::vector<int> pool;
  for (int ph : db.top_phrases(phrase_features, o.phrases)) {
    const DbPhrase& q = db.phrases()[static_cast<std::size_t>(ph)];
    for (int s = q.first; s < q.last; ++s) pool.push_back(s);
  }
  return pool;
}

// Stage 2 over a pool: the top K by node cost.
Stage top_candidates(const MotionDatabase& db, const Segment& test, const std::vector<int>& pool, const MatchOptions& o) {
  std::vector<std::pair<double, int>> c;
  for (int s : pool) c.emplace_back(db.node_cost(test, s, o), s);
  const int k = std::min<int>(o.candidates, static_cast<int>(c.size()));
  std::partial_sort(c.begin(), c.begin() + k, c.end());
  Stage st;
  for (int i = 0; i < k; ++i) st.db.push_back(c[static_cast<std::size_t>(i)].second), st.cost.push_back(c[static_cast<std::size_t>(i)].first);
  return st;
}

}  // namespace

std::vector<Stage> build_trellis(const MotionDatabase& db, const Segmentation& test, int phrase, const MatchOptions& o) {
  const Phrase& p = test.phrases[static_cast<std::size_t>(phrase)];
  const std::vector<int> pool = phrase_pool(db, p.features, o);
  std::vector<Stage> stages;
  for (int t = p.first_segment; t < p.last_segment; ++t) stages.push_back(top_candidates(db, test.segments[static_cast<std::size_t>(t)], pool, o));
  return stages;
}

Stage match_segment(const MotionDatabase& db, const Segment& test, const Eigen::VectorXd& phrase_features, const MatchOptions& o) {
  return top_candidates(db, test, phrase_pool(db, phrase_features, o), o);
}

DecodedPath viterbi(const MotionDatabase& db, const std::vector<Stage>& stages, const MatchOptions& o) {
  DecodedPath out;
  if (stages.empty()) return out;
  std::vector<std::vector<double>> acc(stages.size());
  std::vector<std::vector<int>> back(stages.size());
  acc[0] = stages[0].cost;
  back[0].assign(stages[0].db.size(), -1);
  for (std::size_t t = 1; t < stages.size(); ++t) {
    acc[t].assign(stages[t].db.size(), kInf);
    back[t].assign(stages[t].db.size(), -1);
    for (std::size_t j = 0; j < stages[t].db.size(); ++j) {
      for (std::size_t i = 0; i < stages[t - 1].db.size(); ++i) {
        const double v = acc[t - 1][i] + db.transition_cost(stages[t - 1].db[i], stages[t].db[j], o);
        if (v < acc[t][j]) acc[t][j] = v, back[t][j] = static_cast<int>(i);
      }
      acc[t][j] += stages[t].cost[j];
    }
  }
  int best = static_cast<int>(std::min_element(acc.back().begin(), acc.back().end()) - acc.back().begin());
  out.cost = acc.back()[static_cast<std::size_t>(best)];
  out.db.resize(stages.size());
  for (std::size_t t = stages.size(); t-- > 0;) {
    out.db[t] = stages[t].db[static_cast<std::size_t>(best)];
    best = back[t][static_cast<std::size_t>(best)];
  }
  return out;
}

double path_cost(const MotionDatabase& db, const std::vector<Stage>& stages, const std::vector<int>& choice, const MatchOptions& o) {
  double c = 0;
  for (std::size_t t = 0; t < stages.size(); ++t) {
    const auto it = std::find(stages[t].db.begin(), stages[t].db.end(), choice[t]);
    c += it == stages[t].db.end() ? kInf : stages[t].cost[static_cast<std::size_t>(it - stages[t].db.begin())];
    if (t > 0) c += db.transition_cost(choice[t - 1], choice[t], o);
  }
  return c;
}

StreamingDecoder::StreamingDecoder(const MotionDatabase& db, const MatchOptions& o, int beam, int max_lag)
    : db_(db), o_(o), beam_(std::max(1, beam)), lag_(std::max(0, max_lag)) {}

std::vector<int> StreamingDecoder::commit_upto(int stage_excl, int from_state) {
  // Trace back from state `from_state` of the newest stage; commit stages [first_, stage_excl).
  const int newest = first_ + static_cast<int>(stages_.size()) - 1;
  std::vector<int> idx(stages_.size());
  int s = from_state;
  for (int t = newest; t >= first_; --t) {
    idx[static_cast<std::size_t>(t - first_)] = s;
    s = stages_[static_cast<std::size_t>(t - first_)][static_cast<std::size_t>(s)].back;
  }
  std::vector<int> out;
  const int n = stage_excl - first_;
  for (int k = 0; k < n; ++k) {
    out.push_back(stages_[static_cast<std::size_t>(k)][static_cast<std::size_t>(idx[static_cast<std::size_t>(k)])].db);
    lags_.push_back(newest - (first_ + k));
  }
  // Keep only what descends from the committed choice: the new first stage's states whose back pointer is it.
  if (n > 0 && n < static_cast<int>(stages_.size())) {
    const int keep = idx[static_cast<std::size_t>(n - 1)];
    auto& nxt = stages_[static_cast<std::size_t>(n)];
    for (auto& st : nxt)
      if (st.back != keep) st.cost = kInf;
    for (auto& st : nxt) st.back = -1;
  }
  stages_.erase(stages_.begin(), stages_.begin() + n);
  first_ = stage_excl;
  // Propagate the pruning (infinite costs) forward.
  for (std::size_t t = 1; t < stages_.size(); ++t)
    for (auto& st : stages_[t])
      if (st.back >= 0 && stages_[t - 1][static_cast<std::size_t>(st.back)].cost == kInf) st.cost = kInf;
  return out;
}

std::vector<int> StreamingDecoder::push(const Stage& s) {
  std::vector<State> cur;
  for (std::size_t j = 0; j < s.db.size(); ++j) {
    State st{kInf, s.db[j], -1};
    if (stages_.empty()) {
      st.cost = s.cost[j];
    } else {
      const auto& prev = stages_.back();
      for (std::size_t i = 0; i < prev.size(); ++i) {
        if (prev[i].cost == kInf) continue;
        const double v = prev[i].cost + db_.transition_cost(prev[i].db, s.db[j], o_) + s.cost[j];
        if (v < st.cost) st.cost = v, st.back = static_cast<int>(i);
      }
    }
    cur.push_back(st);
  }
  // Beam: keep the B best states.
  if (static_cast<int>(cur.size()) > beam_) {
    std::vector<double> costs;
    for (const auto& st : cur) costs.push_back(st.cost);
    std::nth_element(costs.begin(), costs.begin() + (beam_ - 1), costs.end());
    const double cut = costs[static_cast<std::size_t>(beam_ - 1)];
    int kept = 0;
    for (auto& st : cur)
      if (st.cost > cut || (st.cost == cut && kept >= beam_)) st.cost = kInf;
      else ++kept;
  }
  stages_.push_back(std::move(cur));
  // Partial traceback: the deepest stage where every surviving state's ancestry meets.
  const int newest = first_ + static_cast<int>(stages_.size()) - 1;
  std::vector<int> anc;
  for (std::size_t j = 0; j < stages_.back().size(); ++j)
    if (stages_.back()[j].cost < kInf) anc.push_back(static_cast<int>(j));
  int converged = -1;  // stage index (absolute) at which all ancestries are one state
  for (int t = newest; t >= first_ && !anc.empty(); --t) {
    std::sort(anc.begin(), anc.end());
    anc.erase(std::unique(anc.begin(), anc.end()), anc.end());
    if (anc.size() == 1) {
      converged = t;
      break;
    }
    if (t == first_) break;
    for (int& a : anc) a = stages_[static_cast<std::size_t>(t - first_)][static_cast<std::size_t>(a)].back;
  }
  int best = 0;
  for (std::size_t j = 1; j < stages_.back().size(); ++j)
    if (stages_.back()[j].cost < stages_.back()[static_cast<std::size_t>(best)].cost) best = static_cast<int>(j);
  std::vector<int> out;
  if (converged >= first_ && converged < newest) {
    out = commit_upto(converged + 1, best);  // stages up to the meeting point are settled
  }
  if (newest - first_ >= lag_) {  // the oldest uncommitted stage is L stages old: force it
    ++forced_;
    // The best state again: commit_upto may have pruned the newest stage.
    best = 0;
    for (std::size_t j = 1; j < stages_.back().size(); ++j)
      if (stages_.back()[j].cost < stages_.back()[static_cast<std::size_t>(best)].cost) best = static_cast<int>(j);
    auto more = commit_upto(newest - lag_ + 1, best);
    out.insert(out.end(), more.begin(), more.end());
  }
  return out;
}

std::vector<int> StreamingDecoder::finish() {
  if (stages_.empty()) return {};
  int best = 0;
  for (std::size_t j = 1; j < stages_.back().size(); ++j)
    if (stages_.back()[j].cost < stages_.back()[static_cast<std::size_t>(best)].cost) best = static_cast<int>(j);
  return commit_upto(first_ + static_cast<int>(stages_.size()), best);
}

Eigen::MatrixXd segment_motion(const MotionDatabase& db, int db_segment, int length, const BlendOptions& o) {
  const auto& segs = db.segments();
  const DbSegment& d = segs[static_cast<std::size_t>(db_segment)];
  const double ratio = static_cast<double>(d.motion.rows()) / std::max(1, length);
  if (o.natural_within <= 0 || std::abs(ratio - 1) > o.natural_within) return resample_rows(d.motion, length);
  if (d.motion.rows() >= length) return d.motion.topRows(length);
  // Shorter: go on with what followed it in its clip; resample only if the clip ends first.
  Eigen::MatrixXd out(length, d.motion.cols());
  Eigen::Index at = 0;
  for (int s = db_segment; s >= 0 && at < length; s = segs[static_cast<std::size_t>(s)].next) {
    const Eigen::MatrixXd& m = segs[static_cast<std::size_t>(s)].motion;
    const Eigen::Index take = std::min<Eigen::Index>(m.rows(), length - at);
    out.middleRows(at, take) = m.topRows(take);
    at += take;
  }
  return at == length ? out : resample_rows(out.topRows(at), length);
}

void join_to(const Eigen::RowVectorXd& start, Eigen::MatrixXd& m, const BlendOptions& o) {
  const Eigen::RowVectorXd offset = start - m.row(0);
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    m.row(i) += (o.settle_s > 0 ? std::exp(-static_cast<double>(i) / (o.settle_s * o.frame_rate)) : 1.0) * offset;
}

Eigen::MatrixXd blend_motion(const MotionDatabase& db, const Segmentation& test, const std::vector<int>& chosen, const BlendOptions& o) {
  const int n = test.segments.empty() ? 0 : test.segments.back().end;
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, 6);
  std::vector<int> seams;
  for (std::size_t t = 0; t < test.segments.size() && t < chosen.size(); ++t) {
    const Segment& s = test.segments[t];
    Eigen::MatrixXd m = segment_motion(db, chosen[t], s.length(), o);
    if (t > 0) {
      join_to(out.row(s.begin - 1), m, o);
      seams.push_back(s.begin);
    }
    out.middleRows(s.begin, s.length()) = m;
  }
  // Drift: at the end of each phrase, pull the pose back to the last chosen segment's own end, linearly.
  for (const Phrase& p : test.phrases) {
    if (p.last_segment - 1 >= static_cast<int>(chosen.size())) continue;
    const Eigen::MatrixXd& last = db.segments()[static_cast<std::size_t>(chosen[static_cast<std::size_t>(p.last_segment - 1)])].motion;
    const Eigen::RowVectorXd drift = out.row(p.end - 1) - last.row(last.rows() - 1);
    const int len = p.end - p.begin;
    for (int i = 0; i < len; ++i) out.row(p.begin + i) -= drift * (len > 1 ? static_cast<double>(i) / (len - 1) : 1.0);
    // Later frames keep continuity with the corrected end.
    if (p.end < n) out.bottomRows(n - p.end).rowwise() -= drift;
  }
  // Seams: a short moving average where the motions meet.
  if (o.smooth > 0) {
    const Eigen::MatrixXd src = out;
    for (int b : seams) {
      for (int i = std::max(0, b - o.smooth); i < std::min(n, b + o.smooth); ++i) {
        Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(6);
        int c = 0;
        for (int k = std::max(0, i - o.smooth); k <= std::min(n - 1, i + o.smooth); ++k) sum += src.row(k), ++c;
        out.row(i) = sum / c;
      }
    }
  }
  return out;
}

Status MotionDatabase::save(const std::string& bundle_dir) const {
  std::error_code ec;
  std::filesystem::create_directories(bundle_dir, ec);
  const int ns = static_cast<int>(segments_.size()), np = static_cast<int>(phrases_.size());
  int total = 0;
  for (const auto& s : segments_) total += static_cast<int>(s.motion.rows());
  Eigen::MatrixXd motion(total, 6), meta(ns, 9), geo(ns, segments_[0].prosody.geometry.size()), con(ns, segments_[0].prosody.contour.size());
  Eigen::MatrixXd pmeta(np, 2), pf(np, phrases_[0].features.size());
  int at = 0;
  for (int i = 0; i < ns; ++i) {
    const DbSegment& s = segments_[static_cast<std::size_t>(i)];
    motion.middleRows(at, s.motion.rows()) = s.motion;
    meta.row(i) << s.clip, s.mirrored ? 1 : 0, s.phrase, s.next, s.prosody.begin, s.prosody.end, s.prosody.voiced_end, at,
        static_cast<double>(s.motion.rows());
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
                                {{"motion", motion}, {"segments", meta}, {"geometry", geo}, {"contours", con}, {"phrases", pmeta}, {"phrase_features", pf}});
      !st.is_ok())
    return st;
  toml::array names;
  for (const auto& c : clips_) names.push_back(c);
  return update_bundle_manifest(bundle_dir, "headmotion",
                                toml::table{{"version", 1}, {"file", "headmotion.mat"}, {"clips", std::move(names)},
                                            {"segments", static_cast<std::int64_t>(ns)}, {"phrases", static_cast<std::int64_t>(np)},
                                            {"max_gap_frames", static_cast<std::int64_t>(so_.max_gap)},
                                            {"breath_frames", static_cast<std::int64_t>(so_.breath)},
                                            {"min_f0", so_.min_f0}, {"max_f0", so_.max_f0}});
}

Result<MotionDatabase> MotionDatabase::load(const std::string& bundle_dir) {
  auto doc = load_bundle_manifest(bundle_dir);
  if (!doc) return doc.status();
  const std::string manifest = (std::filesystem::path(bundle_dir) / kBundleManifest).string();
  const toml::table* t = doc->get_as<toml::table>("headmotion");
  if (t == nullptr) return invalid_argument(manifest + ": error: no [headmotion] table: the bundle has no head-motion database");
  const auto* v = t->get_as<std::int64_t>("version");
  if (v == nullptr || v->get() != 1) return invalid_argument(manifest_position(manifest, t) + ": error: [headmotion] version must be 1");
  const std::string file = (std::filesystem::path(bundle_dir) / "headmotion.mat").string();
  auto f = load_matrices(file, "HEADMOTN", 1);
  if (!f) return f.status();
  const Eigen::MatrixXd *motion = f->find("motion"), *meta = f->find("segments"), *geo = f->find("geometry"), *con = f->find("contours"),
                        *pm = f->find("phrases"), *pf = f->find("phrase_features");
  if (!motion || !meta || !geo || !con || !pm || !pf || meta->cols() != 9 || geo->rows() != meta->rows() || con->rows() != meta->rows() ||
      pf->rows() != pm->rows() || motion->cols() != 6) {
    return data_loss("model file '" + file + "': missing or mismatched matrices");
  }
  MotionDatabase db;
  if (const auto* c = t->get_as<toml::array>("clips"))
    for (const auto& n : *c) db.clips_.push_back(n.value<std::string>().value_or(""));
  db.so_.max_gap = static_cast<int>(t->get_as<std::int64_t>("max_gap_frames") ? t->get_as<std::int64_t>("max_gap_frames")->get() : db.so_.max_gap);
  db.so_.breath = static_cast<int>(t->get_as<std::int64_t>("breath_frames") ? t->get_as<std::int64_t>("breath_frames")->get() : db.so_.breath);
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
  for (Eigen::Index i = 0; i < pm->rows(); ++i) db.phrases_.push_back({static_cast<int>((*pm)(i, 0)), static_cast<int>((*pm)(i, 1)), pf->row(i).transpose()});
  if (db.segments_.size() < 2) return data_loss("model file '" + file + "': fewer than 2 segments");
  db.finish_statistics();
  return db;
}

}  // namespace moodflow::headmotion
