// Bilinear model fitting (alternating SVD), synthesis, bundle storage (see bilinear.hpp).
#include "bilinear/model/bilinear.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <filesystem>
#include <toml++/toml.h>

#include "common/bundle_manifest.hpp"
#include "common/matrix_file.hpp"

namespace moodflow::bilinear {
namespace {

namespace fs = std::filesystem;
constexpr const char* kFile = "bilinear.mat";

// The smallest count of leading singular values whose squares reach `fraction` of the total.
int dims_for(const Eigen::VectorXd& sv, double fraction, int cap) {
  const double total = sv.squaredNorm();
  double acc = 0;
  for (int i = 0; i < sv.size(); ++i) {
    acc += sv[i] * sv[i];
    if (acc >= fraction * total * (1 - 1e-12)) return std::min(i + 1, cap);
  }
  return std::min(static_cast<int>(sv.size()), cap);
}

// Leading `n` right singular vectors of m, as rows (n × m.cols()), and all singular values.
Eigen::MatrixXd leading_rows(const Eigen::MatrixXd& m, int n, Eigen::VectorXd* sv = nullptr) {
  Eigen::BDCSVD<Eigen::MatrixXd> svd(m, Eigen::ComputeThinV);
  if (sv != nullptr) *sv = svd.singularValues();
  Eigen::MatrixXd v = svd.matrixV().leftCols(n).transpose();
  // Fixed signs (largest-magnitude entry of each row positive): reproducible fits.
  for (int r = 0; r < v.rows(); ++r) {
    Eigen::Index at = 0;
    v.row(r).cwiseAbs().maxCoeff(&at);
    if (v(r, at) < 0) v.row(r) *= -1;
  }
  return v;
}


}  // namespace

Result<Eigen::VectorXd> expression_mix(const std::string& spec, const std::vector<std::string>& names) {
  Eigen::VectorXd a = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(names.size()));
  auto trim = [](std::string s) {
    s.erase(0, s.find_first_not_of(" \t"));
    s.erase(s.find_last_not_of(" \t") + 1);
    return s;
  };
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::string name = trim(item);
    double weight = 1.0;
    if (const auto c = name.find(':'); c != std::string::npos) {
      try {
        weight = std::stod(name.substr(c + 1));
      } catch (const std::exception&) {
        return invalid_argument("expression '" + spec + "': '" + name.substr(c + 1) + "' is not a number");
      }
      name = trim(name.substr(0, c));
    }
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end()) {
      std::string all;
      for (const auto& n : names) all += (all.empty() ? "" : ", ") + n;
      return invalid_argument("expression '" + spec + "': the performer has no expression '" + name + "' (it has: " + all + ")");
    }
    a[it - names.begin()] += weight;
  }
  return a;
}

int BilinearModel::expression_index(const std::string& name) const {
  for (std::size_t i = 0; i < names_.size(); ++i) {
    if (names_[i] == name) return static_cast<int>(i);
  }
  return -1;
}

void BilinearModel::build_layouts(const std::vector<Eigen::MatrixXd>& w) {
  const int ni = static_cast<int>(w[0].rows()), nj = static_cast<int>(w[0].cols());
  k_ = static_cast<int>(w.size());
  w_by_content_.resize(static_cast<Eigen::Index>(k_) * ni, nj);
  w_by_expression_.resize(static_cast<Eigen::Index>(k_) * nj, ni);
  for (int k = 0; k < k_; ++k) {
    w_by_content_.middleRows(static_cast<Eigen::Index>(k) * ni, ni) = w[static_cast<std::size_t>(k)];
    w_by_expression_.middleRows(static_cast<Eigen::Index>(k) * nj, nj) = w[static_cast<std::size_t>(k)].transpose();
  }
}

void BilinearModel::synthesize(const Eigen::Ref<const Eigen::VectorXd>& e, const Eigen::Ref<const Eigen::VectorXd>& c,
                               Eigen::Ref<Eigen::VectorXd> y) const {
  const int ni = expression_dims();
  for (int k = 0; k < k_; ++k) {
    y[k] = e.dot(w_by_content_.middleRows(static_cast<Eigen::Index>(k) * ni, ni) * c);
  }
}

Result<BilinearModel> BilinearModel::fit(const Table& t, const FitOptions& o) {
  const int ns = t.styles(), nc = t.contents(), nk = t.dims();
  if (ns < 2) return invalid_argument("bilinear fit: needs at least 2 expressions, got " + std::to_string(ns));
  if (static_cast<int>(t.expressions.size()) != ns) return invalid_argument("bilinear fit: one name per expression");
  if (nc < 2 || nk < 1) return invalid_argument("bilinear fit: needs at least 2 content samples and 1 dimension");
  for (const auto& d : t.data) {
    if (d.rows() != nc || d.cols() != nk) return invalid_argument("bilinear fit: every expression needs C × K data of the same size");
    if (!d.allFinite()) return invalid_argument("bilinear fit: the table has non-finite values");
  }
  for (int a = 0; a < ns; ++a)
    for (int b = a + 1; b < ns; ++b)
      if (t.expressions[static_cast<std::size_t>(a)] == t.expressions[static_cast<std::size_t>(b)])
        return invalid_argument("bilinear fit: expression '" + t.expressions[static_cast<std::size_t>(a)] + "' appears twice");

  // Unfoldings: content (rows s·K + k, columns c) and style (rows c·K + k, columns s).
  Eigen::MatrixXd yc(static_cast<Eigen::Index>(ns) * nk, nc), ys(static_cast<Eigen::Index>(nc) * nk, ns);
  for (int s = 0; s < ns; ++s) {
    yc.middleRows(static_cast<Eigen::Index>(s) * nk, nk) = t.data[static_cast<std::size_t>(s)].transpose();
    for (int c = 0; c < nc; ++c) ys.block(static_cast<Eigen::Index>(c) * nk, s, nk, 1) = t.data[static_cast<std::size_t>(s)].row(c).transpose();
  }
  const double total = yc.squaredNorm();
  if (!(total > 0)) return invalid_argument("bilinear fit: the table is all zero");

  BilinearModel m;
  m.names_ = t.expressions;
  Eigen::VectorXd sv_c, sv_s;
  Eigen::MatrixXd b_all = leading_rows(yc, std::min<int>(nc, static_cast<int>(yc.rows())), &sv_c);
  leading_rows(ys, std::min<int>(ns, static_cast<int>(ys.rows())), &sv_s);
  const int nj = o.content_dims > 0 ? std::min(o.content_dims, static_cast<int>(sv_c.size()))
                                    : dims_for(sv_c, o.variance, static_cast<int>(sv_c.size()));

  if (o.kind == ModelKind::kAsymmetric) {
    m.kind_ = ModelKind::kAsymmetric;
    Eigen::BDCSVD<Eigen::MatrixXd> svd(yc, Eigen::ComputeThinU | Eigen::ComputeThinV);
    Eigen::MatrixXd b = svd.matrixV().leftCols(nj).transpose();                                  // J × C
    Eigen::MatrixXd a = svd.matrixU().leftCols(nj) * svd.singularValues().head(nj).asDiagonal();  // (S·K) × J
    std::vector<Eigen::MatrixXd> w(static_cast<std::size_t>(nk), Eigen::MatrixXd(ns, nj));
    for (int s = 0; s < ns; ++s)
      for (int k = 0; k < nk; ++k) w[static_cast<std::size_t>(k)].row(s) = a.row(static_cast<Eigen::Index>(s) * nk + k);
    m.expr_ = Eigen::MatrixXd::Identity(ns, ns);
    m.content_ = b;
    m.build_layouts(w);
    m.diag_.explained.push_back(svd.singularValues().head(nj).squaredNorm() / total);
    m.diag_.iterations = 1;
    m.diag_.converged = true;
  } else {
    const int ni = o.expression_dims > 0 ? std::min(o.expression_dims, ns) : dims_for(sv_s, o.variance, ns);
    Eigen::MatrixXd b = b_all.topRows(nj);  // J × C
    Eigen::MatrixXd a;                      // I × S
    Eigen::MatrixXd ma(static_cast<Eigen::Index>(nk) * nj, ns), mb(static_cast<Eigen::Index>(nk) * ni, nc);
    double last = -1;
    for (int it = 0; it < o.max_iterations; ++it) {
      // A-step: Z(s, k, j) = Σ_c Y(s, c, k) B(j, c), arranged (k·J + j) × s.
      for (int s = 0; s < ns; ++s) {
        const Eigen::MatrixXd z = b * t.data[static_cast<std::size_t>(s)];  // J × K
        for (int k = 0; k < nk; ++k) ma.block(static_cast<Eigen::Index>(k) * nj, s, nj, 1) = z.col(k);
      }
      a = leading_rows(ma, ni);
      // B-step: Z(c, k, i) = Σ_s Y(s, c, k) A(i, s), arranged (k·I + i) × c.
      mb.setZero();
      for (int s = 0; s < ns; ++s) {
        const Eigen::MatrixXd& y = t.data[static_cast<std::size_t>(s)];  // C × K
        for (int k = 0; k < nk; ++k) {
          for (int i = 0; i < ni; ++i) mb.row(static_cast<Eigen::Index>(k) * ni + i) += a(i, s) * y.col(k).transpose();
        }
      }
      Eigen::VectorXd sv;
      b = leading_rows(mb, nj, &sv);
      const double explained = sv.head(nj).squaredNorm() / total;
      m.diag_.explained.push_back(explained);
      m.diag_.iterations = it + 1;
      if (last >= 0 && std::abs(explained - last) <= o.tolerance * std::max(explained, 1e-300)) {
        m.diag_.converged = true;
        break;
      }
      last = explained;
    }
    // W_k(i, j) = Σ_{s,c} Y(s, c, k) A(i, s) B(j, c).
    std::vector<Eigen::MatrixXd> w(static_cast<std::size_t>(nk), Eigen::MatrixXd::Zero(ni, nj));
    for (int s = 0; s < ns; ++s) {
      const Eigen::MatrixXd z = b * t.data[static_cast<std::size_t>(s)];  // J × K
      for (int k = 0; k < nk; ++k) w[static_cast<std::size_t>(k)] += a.col(s) * z.col(k).transpose();
    }
    m.expr_ = a;
    m.content_ = b;
    m.build_layouts(w);
  }
  // Residual over the table.
  double sse = 0;
  Eigen::VectorXd y(nk);
  for (int s = 0; s < ns; ++s) {
    for (int c = 0; c < nc; ++c) {
      m.synthesize(m.expr_.col(s), m.content_.col(c), y);
      sse += (y - t.data[static_cast<std::size_t>(s)].row(c).transpose()).squaredNorm();
    }
  }
  m.diag_.rms_residual = std::sqrt(sse / (static_cast<double>(ns) * nc * nk));
  return m;
}

Status BilinearModel::save(const std::string& bundle_dir) const {
  if (k_ == 0) return invalid_argument("bilinear model: nothing to save");
  const fs::path dir(bundle_dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return io_error("performer bundle '" + dir.string() + "': cannot create: " + ec.message());
  Eigen::MatrixXd explained(static_cast<Eigen::Index>(diag_.explained.size()), 1);
  for (std::size_t i = 0; i < diag_.explained.size(); ++i) explained(static_cast<Eigen::Index>(i), 0) = diag_.explained[i];
  if (Status st = save_matrices((dir / kFile).string(), "BILINEAR", 1,
                                {{"expression_vectors", expr_}, {"content_vectors", content_}, {"w_by_content", w_by_content_},
                                 {"explained", explained}});
      !st.is_ok())
    return st;
  toml::array names;
  for (const auto& n : names_) names.push_back(n);
  return update_bundle_manifest(
      bundle_dir, "bilinear",
      toml::table{{"version", kVersion},
                  {"file", kFile},
                  {"kind", kind_ == ModelKind::kSymmetric ? "symmetric" : "asymmetric"},
                  {"expressions", std::move(names)},
                  {"expression_dims", static_cast<std::int64_t>(expression_dims())},
                  {"content_dims", static_cast<std::int64_t>(content_dims())},
                  {"dims", static_cast<std::int64_t>(k_)},
                  {"iterations", static_cast<std::int64_t>(diag_.iterations)},
                  {"converged", diag_.converged},
                  {"explained_variance", diag_.explained.empty() ? 0.0 : diag_.explained.back()},
                  {"rms_residual", diag_.rms_residual}});
}

Result<BilinearModel> BilinearModel::load(const std::string& bundle_dir) {
  const fs::path dir(bundle_dir), manifest = dir / kBundleManifest;
  auto loaded = load_bundle_manifest(bundle_dir);
  if (!loaded) return loaded.status();
  const toml::table& doc = *loaded;
  const toml::table* b = doc.get_as<toml::table>("bilinear");
  if (b == nullptr) return invalid_argument(manifest.string() + ": error: no [bilinear] table: the bundle has no expression model");
  auto fail = [&](const toml::node* n, const std::string& what) {
    return invalid_argument(manifest_position(manifest.string(), n ? n : b) + ": error: " + what);
  };
  const auto* version = b->get_as<std::int64_t>("version");
  if (version == nullptr || version->get() < 1 || version->get() > kVersion) {
    return fail(b->get("version"), "[bilinear] version " + (version ? std::to_string(version->get()) : std::string("(missing)")) +
                                       " is not supported (this build reads 1.." + std::to_string(kVersion) + ")");
  }
  BilinearModel m;
  const auto* kind = b->get_as<std::string>("kind");
  if (kind == nullptr || (kind->get() != "symmetric" && kind->get() != "asymmetric")) {
    return fail(b->get("kind"), "[bilinear] kind must be \"symmetric\" or \"asymmetric\"");
  }
  m.kind_ = kind->get() == "symmetric" ? ModelKind::kSymmetric : ModelKind::kAsymmetric;
  const toml::array* names = b->get_as<toml::array>("expressions");
  if (names == nullptr || names->size() < 2) return fail(b->get("expressions"), "[bilinear] needs 'expressions', at least 2 names");
  for (const toml::node& n : *names) {
    if (!n.is_string()) return fail(&n, "[bilinear] expression names must be strings");
    m.names_.push_back(n.as_string()->get());
  }
  std::int64_t ni = 0, nj = 0, nk = 0;
  for (auto [key, v] : {std::pair{"expression_dims", &ni}, {"content_dims", &nj}, {"dims", &nk}}) {
    const auto* x = b->get_as<std::int64_t>(key);
    if (x == nullptr || x->get() < 1) return fail(b->get(key), std::string("[bilinear] needs a positive integer '") + key + "'");
    *v = x->get();
  }
  const auto* file = b->get_as<std::string>("file");
  const std::string path = (dir / (file ? file->get() : std::string(kFile))).string();
  auto f = load_matrices(path, "BILINEAR", 1);
  if (!f) return f.status();
  const Eigen::MatrixXd* e = f->find("expression_vectors");
  const Eigen::MatrixXd* c = f->find("content_vectors");
  const Eigen::MatrixXd* w = f->find("w_by_content");
  if (e == nullptr || c == nullptr || w == nullptr) return data_loss("model file '" + path + "': missing a matrix");
  const auto ns = static_cast<std::int64_t>(m.names_.size());
  if (e->rows() != ni || e->cols() != ns) {
    return data_loss("model file '" + path + "': expression vectors are " + std::to_string(e->rows()) + " × " +
                     std::to_string(e->cols()) + ", but " + manifest_position(manifest.string(), b) + " says " + std::to_string(ni) + " dims × " +
                     std::to_string(ns) + " expressions");
  }
  if (c->rows() != nj || w->rows() != nk * ni || w->cols() != nj) {
    return data_loss("model file '" + path + "': basis sizes do not match " + manifest_position(manifest.string(), b) + " (I = " +
                     std::to_string(ni) + ", J = " + std::to_string(nj) + ", K = " + std::to_string(nk) + ")");
  }
  m.expr_ = *e;
  m.content_ = *c;
  std::vector<Eigen::MatrixXd> wk(static_cast<std::size_t>(nk));
  for (std::int64_t k = 0; k < nk; ++k) wk[static_cast<std::size_t>(k)] = w->middleRows(k * ni, ni);
  m.build_layouts(wk);
  if (const Eigen::MatrixXd* x = f->find("explained")) {
    for (Eigen::Index i = 0; i < x->rows(); ++i) m.diag_.explained.push_back((*x)(i, 0));
  }
  m.diag_.iterations = static_cast<int>(b->get_as<std::int64_t>("iterations") ? b->get_as<std::int64_t>("iterations")->get() : 0);
  m.diag_.converged = b->get_as<bool>("converged") && b->get_as<bool>("converged")->get();
  m.diag_.rms_residual = b->get("rms_residual") ? b->get("rms_residual")->value<double>().value_or(0) : 0;
  return m;
}

}  // namespace moodflow::bilinear
