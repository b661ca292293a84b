// Blending (see motion.hpp): each chosen database segment fitted to its test segment's length, joined to the
// previous one by a decaying offset, and a phrase's drift pulled back at its end.
#include <algorithm>
#include <cmath>

#include "headmotion/model/motion.hpp"

namespace moodflow::headmotion {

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

Eigen::MatrixXd blend_motion(const MotionDatabase& db, const Segmentation& test, const std::vector<int>& chosen,
                             const BlendOptions& o) {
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
    const Eigen::MatrixXd& last =
        db.segments()[static_cast<std::size_t>(chosen[static_cast<std::size_t>(p.last_segment - 1)])].motion;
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

}  // namespace moodflow::headmotion
