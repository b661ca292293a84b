// Speech features, voice activity and the banded DTW of retiming (see retime.hpp).
#include "retime/model/retime.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include "common/mfcc.hpp"

namespace moodflow::retime {
namespace {

constexpr int kCepstra = 12;
constexpr int kStatic = kCepstra + 1;  // + log energy
constexpr int kDims = 2 * kStatic;     // + deltas
constexpr int kDeltaWidth = 2;
constexpr double kSpeechLevel = 0.30, kPauseLevel = 0.20;  // of (peak − floor) above the floor
constexpr int kSmoothFrames = 2;                           // ± frames of the map's moving average (50 ms)

double percentile(std::vector<double> v, double q) {
  const auto k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1));
  std::nth_element(v.begin(), v.begin() + static_cast<long>(k), v.end());
  return v[k];
}

std::string seconds(double s) {
  std::ostringstream o;
  o.precision(2);
  o << std::fixed << s << " s";
  return o.str();
}

}  // namespace

Result<SpeechFeatures> speech_features(const std::vector<float>& mono, int rate, double band_limit_hz) {
  if (rate < 8000 || rate > 192000) return invalid_argument("retime: a sample rate of " + std::to_string(rate) + " Hz cannot be used (8 kHz .. 192 kHz)");
  if (static_cast<double>(mono.size()) < 0.1 * rate) return invalid_argument("retime: less than 0.1 s of audio");
  for (float v : mono) {
    if (!std::isfinite(v)) return invalid_argument("retime: the audio has non-finite samples");
  }
  MfccOptions mo;
  mo.coefficients = kCepstra;
  mo.high_hz = std::min(band_limit_hz, rate / 2.0);
  MfccAnalyzer mfcc(rate, mo);
  const long n = static_cast<long>(mono.size());
  const double duration = static_cast<double>(n) / rate;
  const int frames = static_cast<int>(std::floor(duration / kStepS)) + 1;
  SpeechFeatures out;
  out.duration_s = duration;
  out.energy_db.resize(static_cast<std::size_t>(frames));
  Eigen::Matrix<double, Eigen::Dynamic, kStatic, Eigen::RowMajor> st(frames, kStatic);
  for (int k = 0; k < frames; ++k) {
    double e = 0;
    mfcc.frame(mono.data(), n, std::lround(k * kStepS * rate), st.row(k).data(), &e);
    st(k, kCepstra) = e;
    out.energy_db[static_cast<std::size_t>(k)] = e;
  }
  // Voice activity.
  const double floor = percentile(out.energy_db, 0.10), peak = percentile(out.energy_db, 0.95);
  if (peak - floor < 6.0 || peak < -80.0) {
    return invalid_argument("retime: no speech found (the level varies by " + std::to_string(static_cast<int>(peak - floor)) +
                            " dB only, peak " + std::to_string(static_cast<int>(peak)) + " dB)");
  }
  const double speech = floor + kSpeechLevel * (peak - floor), pause = floor + kPauseLevel * (peak - floor);
  out.pause.resize(static_cast<std::size_t>(frames));
  for (int k = 0; k < frames; ++k) out.pause[static_cast<std::size_t>(k)] = out.energy_db[static_cast<std::size_t>(k)] < pause;
  auto is_speech = [&](int k) { return k >= 0 && k < frames && out.energy_db[static_cast<std::size_t>(k)] > speech; };
  auto run_at = [&](int k) {  // 3 speech frames of the 5 from k
    int c = 0;
    for (int q = 0; q < 5; ++q) c += is_speech(k + q);
    return c >= 3;
  };
  int begin = 0, end = frames;
  while (begin < frames && !run_at(begin)) ++begin;
  while (end > begin && !run_at(end - 5)) --end;
  if (end - begin < 5) return invalid_argument("retime: no speech found (no run of 30 ms above the speech level)");
  out.speech_begin = std::max(0, begin - 3);
  out.speech_end = std::min(frames, end + 3);
  // Deltas, then normalisation over the speech.
  Eigen::MatrixXd all(frames, kDims);
  all.leftCols(kStatic) = st;
  double denom = 0;
  for (int q = 1; q <= kDeltaWidth; ++q) denom += 2.0 * q * q;
  for (int k = 0; k < frames; ++k) {
    Eigen::Matrix<double, 1, kStatic> d = Eigen::Matrix<double, 1, kStatic>::Zero();
    for (int q = 1; q <= kDeltaWidth; ++q) d += q * (st.row(std::min(frames - 1, k + q)) - st.row(std::max(0, k - q)));
    all.block(k, kStatic, 1, kStatic) = d / denom;
  }
  const auto sp = all.middleRows(out.speech_begin, out.speech_end - out.speech_begin);
  const Eigen::RowVectorXd mean = sp.colwise().mean();
  const Eigen::RowVectorXd sd = ((sp.rowwise() - mean).array().square().colwise().mean()).sqrt().max(1e-6).matrix();
  out.features = ((all.rowwise() - mean).array().rowwise() / sd.array()).matrix().cast<float>();
  return out;
}

double TimeMap::at(double t_new) const noexcept {
  const double u = t_new - new_start_s;
  if (source_s.empty()) return std::clamp(source_start_s + u, source_start_s, source_end_s);
  const double k = u / kStepS;
  const auto last = static_cast<double>(source_s.size() - 1);
  double t;
  if (k <= 0) {
    t = source_s.front() + u;
  } else if (k >= last) {
    t = source_s.back() + (u - last * kStepS);
  } else {
    const auto k0 = static_cast<std::size_t>(k);
    const double f = k - static_cast<double>(k0);
    t = source_s[k0] + f * (source_s[k0 + 1] - source_s[k0]);
  }
  return std::clamp(t, source_start_s, source_end_s);
}

void TimeMap::shift(double source_start, double new_start) noexcept {
  for (double& s : source_s) s += source_start - source_start_s;
  source_end_s += source_start - source_start_s;
  source_start_s = source_start;
  new_start_s = new_start;
}

Result<Alignment> align(const SpeechFeatures& src, const SpeechFeatures& tgt, const AlignOptions& o) {
  if (src.features.cols() != kDims || tgt.features.cols() != kDims) return invalid_argument("retime: features of the wrong size");
  if (!(o.band > 0)) return invalid_argument("retime: the band must be positive");
  const int sb = src.speech_begin, tb = tgt.speech_begin;
  const int m = src.speech_end - sb, n = tgt.speech_end - tb;  // j: source frames, i: new frames
  if (n < 2 || m < 2) return invalid_argument("retime: too little speech to align");
  auto A = tgt.features.middleRows(tb, n);
  auto B = src.features.middleRows(sb, m);
  const Eigen::VectorXf na = A.rowwise().squaredNorm(), nb = B.rowwise().squaredNorm();
  // The band: row i holds j in [lo[i], lo[i] + width[i]).
  std::vector<int> lo(static_cast<std::size_t>(n)), width(static_cast<std::size_t>(n));
  std::vector<std::int64_t> offset(static_cast<std::size_t>(n) + 1, 0);
  const double band = std::min(o.band, 1.0);
  for (int i = 0; i < n; ++i) {
    const double x = static_cast<double>(i) / (n - 1);
    const int a = std::max(0, static_cast<int>(std::ceil((x - band) * (m - 1) - 1e-9)));
    const int b = std::min(m - 1, static_cast<int>(std::floor((x + band) * (m - 1) + 1e-9)));
    lo[static_cast<std::size_t>(i)] = a;
    width[static_cast<std::size_t>(i)] = std::max(0, b - a + 1);
    offset[static_cast<std::size_t>(i) + 1] = offset[static_cast<std::size_t>(i)] + width[static_cast<std::size_t>(i)];
  }
  enum : std::uint8_t { kNone, kDiag, kSkipSource, kSkipNew, kSkipSource2, kSkipNew2, kHold, kJump };
  std::vector<std::uint8_t> step(static_cast<std::size_t>(offset.back()), kNone);
  const double inf = std::numeric_limits<double>::infinity();
  // Rolling rows i .. i − 3 of acc and d, each over every j (+ 3 in front, so that j − 3 needs no test), inf outside
  // the row's band: a reused row is reset over its old band only, so the rows cost O(band), not O(m).
  // float: the sums of a few thousand distances of ~1 keep 7 digits, and twice as many cells fit the cache.
  constexpr int kPad = 3;
  constexpr float finf = std::numeric_limits<float>::infinity();
  std::vector<float> acc[4], dist[4];
  for (int r = 0; r < 4; ++r) acc[r].assign(static_cast<std::size_t>(m + kPad), finf), dist[r].assign(static_cast<std::size_t>(m + kPad), finf);
  const std::vector<float> none(static_cast<std::size_t>(m + kPad), finf);  // rows before the first
  auto row = [&](std::vector<float>* rows, int i) -> const float* { return i >= 0 ? rows[i & 3].data() + kPad : none.data() + kPad; };
  Eigen::VectorXf dots;
  double background = 0, cells = 0;  // the mean distance of all frame pairs in the band
  const std::uint8_t* pause_new = tgt.pause.data() + tb;
  const std::uint8_t* pause_src = src.pause.data() + sb;
  for (int i = 0; i < n; ++i) {
    const int l = lo[static_cast<std::size_t>(i)], w = width[static_cast<std::size_t>(i)];
    float* a0 = acc[i & 3].data() + kPad;
    float* d0 = dist[i & 3].data() + kPad;
    if (i >= 4) {
      const int ol = lo[static_cast<std::size_t>(i - 4)], ow = width[static_cast<std::size_t>(i - 4)];
      std::fill(a0 + ol, a0 + ol + ow, finf);
      std::fill(d0 + ol, d0 + ol + ow, finf);
    }
    if (w == 0) continue;
    dots.noalias() = B.middleRows(l, w) * A.row(i).transpose();
    for (int q = 0; q < w; ++q) {
      d0[l + q] = std::sqrt(std::max(0.0f, na[i] + nb[l + q] - 2 * dots[q]));
      background += d0[l + q];
    }
    cells += w;
    const float *a1 = row(acc, i - 1), *a2 = row(acc, i - 2), *a3 = row(acc, i - 3);
    const float *d1 = row(dist, i - 1), *d2 = row(dist, i - 2);
    std::uint8_t* st = step.data() + offset[static_cast<std::size_t>(i)] - l;
    const bool pn = pause_new[i] != 0, pn1 = i >= 1 && pause_new[i - 1] != 0;
    for (int j = l; j < l + w; ++j) {
      const float d = d0[j];
      if (i == 0 && j == 0) {
        a0[0] = d;  // lo[0] is 0
        continue;
      }
      // d0[j − 1], d0[j − 2] left of the band are inf, and so are the steps through them.
      float best = a1[j - 1] + 2 * d;
      std::uint8_t how = kDiag;
      if (const float c = a1[j - 2] + 2 * d0[j - 1] + d; c < best) best = c, how = kSkipSource;
      if (const float c = a2[j - 1] + 2 * d1[j] + d; c < best) best = c, how = kSkipNew;
      if (const float c = a1[j - 3] + 2 * d0[j - 2] + d0[j - 1] + d; c < best) best = c, how = kSkipSource2;
      if (const float c = a3[j - 1] + 2 * d2[j] + d1[j] + d; c < best) best = c, how = kSkipNew2;
      if (pn && pause_src[j]) {
        if (pn1) {
          if (const float c = a1[j] + d; c < best) best = c, how = kHold;
        }
        if (j >= 1 && pause_src[j - 1]) {
          if (const float c = a0[j - 1] + d; c < best) best = c, how = kJump;
        }
      }
      a0[j] = best;
      st[j] = best < finf ? how : kNone;
    }
  }
  const double total = row(acc, n - 1)[m - 1];  // inf when no path reached the end
  if (!(total < inf)) {
    return invalid_argument("retime: no alignment within the band (speech of " + seconds(m * kStepS) + " and " +
                            seconds(n * kStepS) + ": the timing differs too much, or they are not the same text)");
  }
  // Back-track: per new frame, the sum and count of its source frames; and the longest hold.
  std::vector<double> jsum(static_cast<std::size_t>(n), 0.0), jcount(static_cast<std::size_t>(n), 0.0);
  int i = n - 1, j = m - 1, hold = 0, longest = 0;
  auto visit = [&](int a, int b) { jsum[static_cast<std::size_t>(a)] += b, jcount[static_cast<std::size_t>(a)] += 1; };
  visit(i, j);
  while (i > 0 || j > 0) {
    const std::uint8_t how = step[static_cast<std::size_t>(offset[static_cast<std::size_t>(i)] + (j - lo[static_cast<std::size_t>(i)]))];
    hold = how == kHold ? hold + 1 : 0;
    longest = std::max(longest, hold);
    switch (how) {
      case kDiag: --i, --j; break;
      case kSkipSource: visit(i, j - 1), --i, j -= 2; break;
      case kSkipNew: visit(i - 1, j), i -= 2, --j; break;
      case kSkipSource2: visit(i, j - 1), visit(i, j - 2), --i, j -= 3; break;
      case kSkipNew2: visit(i - 1, j), visit(i - 2, j), i -= 3, --j; break;
      case kHold: --i; break;
      case kJump: --j; break;
      default: return internal_error("retime: broken path");
    }
    visit(i, j);
  }
  Alignment out;
  out.cost = total / (n + m) / std::max(1e-9, background / std::max(1.0, cells));
  out.longest_hold_s = longest * kStepS;
  // The speech part of the map, smoothed.
  std::vector<double> raw(static_cast<std::size_t>(n)), sm(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) raw[static_cast<std::size_t>(k)] = jsum[static_cast<std::size_t>(k)] / jcount[static_cast<std::size_t>(k)];
  for (int k = 0; k < n; ++k) {
    double s = 0;
    int c = 0;
    for (int q = std::max(0, k - kSmoothFrames); q <= std::min(n - 1, k + kSmoothFrames); ++q) s += raw[static_cast<std::size_t>(q)], ++c;
    sm[static_cast<std::size_t>(k)] = s / c;
  }
  sm.front() = raw.front(), sm.back() = raw.back();  // the speech's ends meet
  const int total_frames = static_cast<int>(tgt.energy_db.size());
  TimeMap& map = out.map;
  map.source_end_s = src.duration_s;
  map.source_s.resize(static_cast<std::size_t>(total_frames));
  for (int k = 0; k < total_frames; ++k) {
    double jf;
    if (k < tb) jf = sb - (tb - k);
    else if (k >= tb + n) jf = sb + m - 1 + (k - (tb + n - 1));
    else jf = sb + sm[static_cast<std::size_t>(k - tb)];
    map.source_s[static_cast<std::size_t>(k)] = std::clamp(jf * kStepS, 0.0, src.duration_s);  // sample time
  }
  for (std::size_t k = 1; k < map.source_s.size(); ++k) map.source_s[k] = std::max(map.source_s[k], map.source_s[k - 1]);
  // How much the timing changes.
  double dev = 0;
  for (int k = 0; k < n; ++k) dev += std::abs(sm[static_cast<std::size_t>(k)] - static_cast<double>(k) * (m - 1) / (n - 1));
  out.linear_deviation_ms = dev / n * kStepS * 1000;
  std::vector<double> rates;
  for (int k = 0; k + 10 < n; k += 5) rates.push_back((sm[static_cast<std::size_t>(k) + 10] - sm[static_cast<std::size_t>(k)]) / 10.0);
  if (!rates.empty()) out.rate_p5 = percentile(rates, 0.05), out.rate_p95 = percentile(rates, 0.95);
  out.source_speech_s[0] = sb * kStepS, out.source_speech_s[1] = (sb + m) * kStepS;
  out.new_speech_s[0] = tb * kStepS, out.new_speech_s[1] = (tb + n) * kStepS;
  return out;
}

Result<Alignment> align_audio(const std::vector<float>& source, int source_rate, const std::vector<float>& target,
                              int target_rate, const AlignOptions& o) {
  const double limit = std::min({7600.0, source_rate / 2.0, target_rate / 2.0});
  auto a = speech_features(source, source_rate, limit);
  if (!a) return Status(a.status().code(), "the source take: " + a.status().message());
  auto b = speech_features(target, target_rate, limit);
  if (!b) return Status(b.status().code(), "the new speech: " + b.status().message());
  return align(*a, *b, o);
}

Status write_map_csv(const TimeMap& map, const std::string& path) {
  std::ofstream f(path, std::ios::trunc);
  if (!f) return io_error(path + ": cannot write");
  f << "t_new_s,t_source_s\n";
  char line[64];
  for (std::size_t k = 0; k < map.source_s.size(); ++k) {
    std::snprintf(line, sizeof line, "%.5f,%.5f\n", map.new_start_s + static_cast<double>(k) * kStepS, map.source_s[k]);
    f << line;
  }
  f.flush();
  if (!f) return io_error(path + ": write failed (disk full?)");
  return Status::ok();
}

Result<TimeMap> read_map_csv(const std::string& path) {
  std::ifstream f(path);
  if (!f) return not_found(path + ": cannot open the time map");
  std::string line;
  if (!std::getline(f, line) || line.rfind("t_new_s,t_source_s", 0) != 0) {
    return invalid_argument(path + ":1: not a time map (the header must be t_new_s,t_source_s)");
  }
  TimeMap map;
  int lineno = 1;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty()) continue;
    double tn = 0, ts = 0;
    char comma = 0;
    std::istringstream in(line);
    if (!(in >> tn >> comma >> ts) || comma != ',' || !std::isfinite(tn) || !std::isfinite(ts) || ts < 0) {
      return invalid_argument(path + ":" + std::to_string(lineno) + ": expected t_new_s,t_source_s (two finite numbers, t_source_s ≥ 0)");
    }
    if (map.source_s.empty()) map.new_start_s = tn;
    const double expect = map.new_start_s + static_cast<double>(map.source_s.size()) * kStepS;
    if (std::abs(tn - expect) > 1e-3) {
      return invalid_argument(path + ":" + std::to_string(lineno) + ": t_new_s " + std::to_string(tn) + " where " +
                              std::to_string(expect) + " was due (one row per 10 ms)");
    }
    if (!map.source_s.empty() && ts + 1e-9 < map.source_s.back()) {
      return invalid_argument(path + ":" + std::to_string(lineno) + ": t_source_s goes back in time (the map must be monotone)");
    }
    map.source_s.push_back(ts);
  }
  if (map.source_s.size() < 2) return invalid_argument(path + ": the time map has fewer than 2 rows");
  map.source_end_s = map.source_s.back();
  return map;
}

}  // namespace moodflow::retime
