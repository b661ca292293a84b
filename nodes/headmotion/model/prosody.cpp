// Pitch cleaning, segmentation at voiced onsets, phrase and segment features (see prosody.hpp).
#include "headmotion/model/prosody.hpp"

#include <algorithm>
#include <cmath>

namespace moodflow::headmotion {

double semitones(double hz) { return 12.0 * std::log2(hz / 100.0); }

std::vector<double> clean_pitch(const std::vector<double>& in, const SegmentOptions& o) {
  std::vector<double> f(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) f[i] = in[i] >= o.min_f0 && in[i] <= o.max_f0 ? in[i] : 0.0;
  for (std::size_t i = 1; i + 1 < f.size(); ++i) {
    const double a = f[i - 1], b = f[i], c = f[i + 1];
    if (a <= 0 || b <= 0 || c <= 0) continue;
    const bool neighbours_agree = std::max(a, c) / std::min(a, c) < 1.25;
    const bool jump = (b > 1.6 * a && b > 1.6 * c) || (b < a / 1.6 && b < c / 1.6);
    if (neighbours_agree && jump) f[i] = 0.5 * (a + c);
  }
  // Fill short gaps between voiced frames (in semitones).
  std::size_t i = 0;
  while (i < f.size()) {
    if (f[i] > 0) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < f.size() && f[j] <= 0) ++j;
    if (i > 0 && j < f.size() && static_cast<int>(j - i) <= o.max_gap) {
      const double s0 = semitones(f[i - 1]), s1 = semitones(f[j]);
      for (std::size_t k = i; k < j; ++k) {
        const double u = static_cast<double>(k - i + 1) / static_cast<double>(j - i + 1);
        f[k] = 100.0 * std::exp2((s0 + u * (s1 - s0)) / 12.0);
      }
    }
    i = j;
  }
  return f;
}

Segmentation segment_pitch(const std::vector<double>& f0, double rate, const SegmentOptions& o) {
  Segmentation s;
  const int n = static_cast<int>(f0.size());
  std::vector<int> onsets;
  for (int i = 0; i < n; ++i)
    if (f0[static_cast<std::size_t>(i)] > 0 && (i == 0 || f0[static_cast<std::size_t>(i - 1)] <= 0)) onsets.push_back(i);
  if (onsets.empty()) return s;
  for (std::size_t k = 0; k < onsets.size(); ++k) {
    Segment g;
    g.begin = k == 0 ? 0 : onsets[k];
    g.end = k + 1 < onsets.size() ? onsets[k + 1] : n;
    int v = onsets[k];
    while (v < n && f0[static_cast<std::size_t>(v)] > 0) ++v;
    g.voiced_end = v;
    std::vector<double> st;
    for (int i = onsets[k]; i < v; ++i) st.push_back(semitones(f0[static_cast<std::size_t>(i)]));
    const int m = static_cast<int>(st.size());
    double mn = st[0], mx = st[0], mean = 0, smin = 0, smax = 0, curv = 0;
    for (double x : st) mn = std::min(mn, x), mx = std::max(mx, x), mean += x;
    mean /= m;
    double var = 0;
    for (double x : st) var += (x - mean) * (x - mean);
    for (int i = 1; i < m; ++i) {
      const double sl = (st[static_cast<std::size_t>(i)] - st[static_cast<std::size_t>(i - 1)]) * rate;
      smin = i == 1 ? sl : std::min(smin, sl);
      smax = i == 1 ? sl : std::max(smax, sl);
    }
    for (int i = 1; i + 1 < m; ++i) curv += st[static_cast<std::size_t>(i + 1)] - 2 * st[static_cast<std::size_t>(i)] + st[static_cast<std::size_t>(i - 1)];
    if (m > 2) curv = curv / (m - 2) * rate * rate;
    g.geometry.resize(8);
    g.geometry << mn, mx, mx - mn, smin, smax, curv, mean, std::sqrt(var / m);
    g.contour.resize(o.contour_points);
    for (int p = 0; p < o.contour_points; ++p) {
      const double x = m == 1 ? 0.0 : static_cast<double>(p) * (m - 1) / (o.contour_points - 1);
      const int a = static_cast<int>(std::floor(x)), b = std::min(a + 1, m - 1);
      g.contour[p] = st[static_cast<std::size_t>(a)] + (x - a) * (st[static_cast<std::size_t>(b)] - st[static_cast<std::size_t>(a)]);
    }
    s.segments.push_back(std::move(g));
  }
  // Phrases: a segment whose unvoiced tail is a breath ends its phrase.
  int first = 0;
  for (int k = 0; k < static_cast<int>(s.segments.size()); ++k) {
    const Segment& g = s.segments[static_cast<std::size_t>(k)];
    const bool last = k + 1 == static_cast<int>(s.segments.size());
    if (last || g.end - g.voiced_end >= o.breath) {
      Phrase p;
      p.first_segment = first;
      p.last_segment = k + 1;
      p.begin = s.segments[static_cast<std::size_t>(first)].begin;
      p.end = g.end;
      double voiced = 0, unvoiced = 0, mn = 1e9, mx = -1e9, sum = 0, sum2 = 0;
      int nv = 0;
      for (int q = first; q <= k; ++q) {
        const Segment& h = s.segments[static_cast<std::size_t>(q)];
        int onset = h.begin;
        while (onset < h.end && f0[static_cast<std::size_t>(onset)] <= 0) ++onset;
        voiced += h.voiced_end - onset;
        unvoiced += h.end - h.voiced_end;
        for (int i = onset; i < h.voiced_end; ++i) {
          const double x = semitones(f0[static_cast<std::size_t>(i)]);
          mn = std::min(mn, x), mx = std::max(mx, x), sum += x, sum2 += x * x, ++nv;
        }
      }
      const int ns = k + 1 - first;
      const double dur = (p.end - p.begin) / rate, mean = nv ? sum / nv : 0;
      p.features.resize(7);
      p.features << ns / std::max(dur, 1e-3), voiced / ns / rate, unvoiced / ns / rate, mn, mx, mean,
          std::sqrt(std::max(0.0, nv ? sum2 / nv - mean * mean : 0.0));
      for (int q = first; q <= k; ++q) s.segments[static_cast<std::size_t>(q)].phrase = static_cast<int>(s.phrases.size());
      s.phrases.push_back(std::move(p));
      first = k + 1;
    }
  }
  return s;
}

}  // namespace moodflow::headmotion
