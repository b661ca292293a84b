// Similarity Procrustes (Umeyama 1991, in its 2-D closed form) and the generalised Procrustes mean for paper Eq. 1's
// shape vectors. Pure functions, thread-safe. align_similarity() uses fixed-size Eigen types only: no heap allocation.
#include "tracking/model/procrustes.hpp"

#include <algorithm>
#include <cmath>

namespace moodflow::face {

Points2 Similarity::apply(const Points2& points) const {
  Points2 out;
  apply(points, out);
  return out;
}

void Similarity::apply(const Points2& points, Points2& out) const {
  if (out.rows() != points.rows()) out.resize(points.rows(), 2);
  const Eigen::Matrix2d a = scale * rotation;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const double x = points(i, 0), y = points(i, 1);
    out(i, 0) = a(0, 0) * x + a(0, 1) * y + translation.x();
    out(i, 1) = a(1, 0) * x + a(1, 1) * y + translation.y();
  }
}

Similarity Similarity::inverse() const {
  Similarity inv;
  inv.scale = scale != 0.0 ? 1.0 / scale : 0.0;
  inv.rotation = rotation.transpose();
  inv.translation = -inv.scale * (inv.rotation * translation);
  return inv;
}

double Similarity::angle_rad() const { return std::atan2(rotation(1, 0), rotation(0, 0)); }

Eigen::Matrix<double, 2, 3> Similarity::matrix() const {
  Eigen::Matrix<double, 2, 3> m;
  m.leftCols<2>() = scale * rotation;
  m.col(2) = translation;
  return m;
}

Eigen::Vector2d centroid(const Points2& points) {
  if (points.rows() == 0) return Eigen::Vector2d::Zero();
  return points.colwise().mean().transpose();
}

double rms_size(const Points2& points) {
  if (points.rows() == 0) return 0.0;
  const Eigen::Vector2d c = centroid(points);
  double sum = 0.0;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    sum += (points.row(i).transpose() - c).squaredNorm();
  }
  return std::sqrt(sum / static_cast<double>(points.rows()));
}

Points2 normalise(const Points2& points) {
  Points2 out = points;
  if (points.rows() == 0) return out;
  const Eigen::Vector2d c = centroid(points);
  out.col(0).array() -= c.x();
  out.col(1).array() -= c.y();
  const double size = rms_size(out);
  if (size > 0.0) out /= size;
  return out;
}

Similarity align_similarity(const Points2& from, const Points2& to) {
  Similarity t;
  const Eigen::Index n = std::min(from.rows(), to.rows());
  if (n == 0) return t;
  Eigen::Vector2d mu_from = Eigen::Vector2d::Zero(), mu_to = Eigen::Vector2d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    mu_from += from.row(i).transpose();
    mu_to += to.row(i).transpose();
  }
  mu_from /= static_cast<double>(n);
  mu_to /= static_cast<double>(n);

  // Cross-covariance Σ = (1/n) Σ_i (to_i − μ_to)(from_i − μ_from)' and the spread of `from`.
  Eigen::Matrix2d sigma = Eigen::Matrix2d::Zero();
  double var_from = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector2d f = from.row(i).transpose() - mu_from;
    const Eigen::Vector2d g = to.row(i).transpose() - mu_to;
    sigma += g * f.transpose();
    var_from += f.squaredNorm();
  }
  sigma /= static_cast<double>(n);
  var_from /= static_cast<double>(n);
  if (!(var_from > 0.0)) {
    t.translation = mu_to - mu_from;
    return t;
  }

  // Umeyama's solution, which in 2-D has a closed form: the rotation R(θ) maximising tr(R'Σ) =
  // cos θ·(Σ00 + Σ11) + sin θ·(Σ10 − Σ01), and scale = that maximum / var_from. Only rotations are searched,
  // so a reflection (Umeyama's det-correction case) can never come out.
  const double c = sigma(0, 0) + sigma(1, 1);
  const double s = sigma(1, 0) - sigma(0, 1);
  const double norm = std::hypot(c, s);
  const double cos_t = norm > 0.0 ? c / norm : 1.0;
  const double sin_t = norm > 0.0 ? s / norm : 0.0;
  t.rotation << cos_t, -sin_t, sin_t, cos_t;
  t.scale = norm / var_from;
  t.translation = mu_to - t.scale * (t.rotation * mu_from);
  return t;
}

Points2 procrustes_mean(const std::vector<Points2>& shapes, int iterations, double tolerance) {
  if (shapes.empty()) return {};
  const Eigen::Index n_points = shapes.front().rows();
  std::vector<Points2> normalised;
  normalised.reserve(shapes.size());
  for (const Points2& s : shapes) normalised.push_back(normalise(s));

  const Points2 reference = normalised.front();
  Points2 mean = reference;
  Points2 aligned(n_points, 2);
  Points2 sum(n_points, 2);
  for (int it = 0; it < iterations; ++it) {
    sum.setZero();
    for (const Points2& s : normalised) {
      align_similarity(s, mean).apply(s, aligned);
      sum += aligned;
    }
    Points2 next = normalise(sum / static_cast<double>(normalised.size()));
    // Pin the orientation to the reference: rotation only (next is centred with unit size already).
    const Similarity to_ref = align_similarity(next, reference);
    next = next * to_ref.rotation.transpose();
    const double change = std::sqrt((next - mean).squaredNorm() / static_cast<double>(n_points));
    mean = std::move(next);
    if (change < tolerance) break;
  }
  return mean;
}

Eigen::VectorXd to_shape_vector(const Points2& points) {
  Eigen::VectorXd x(2 * points.rows());
  to_shape_vector(points, x);
  return x;
}

void to_shape_vector(const Points2& points, Eigen::Ref<Eigen::VectorXd> out) {
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    out(2 * i) = points(i, 0);
    out(2 * i + 1) = points(i, 1);
  }
}

Points2 from_shape_vector(const Eigen::VectorXd& x) {
  Points2 p(x.size() / 2, 2);
  from_shape_vector(x, p);
  return p;
}

void from_shape_vector(const Eigen::Ref<const Eigen::VectorXd>& x, Points2& out) {
  const Eigen::Index n = x.size() / 2;
  if (out.rows() != n) out.resize(n, 2);
  for (Eigen::Index i = 0; i < n; ++i) {
    out(i, 0) = x(2 * i);
    out(i, 1) = x(2 * i + 1);
  }
}

}  // namespace moodflow::face
