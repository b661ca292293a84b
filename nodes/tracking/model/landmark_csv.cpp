// read_landmark_csv (see landmark_csv.hpp).
#include "landmark_csv.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <map>

namespace moodflow::face {
namespace {

std::vector<std::string_view> split(std::string_view s) {
  std::vector<std::string_view> out;
  std::size_t start = 0;
  for (;;) {
    const std::size_t c = s.find(',', start);
    std::string_view f = s.substr(start, c == std::string_view::npos ? std::string_view::npos : c - start);
    while (!f.empty() && (f.front() == ' ' || f.front() == '\t')) f.remove_prefix(1);
    while (!f.empty() && (f.back() == ' ' || f.back() == '\r' || f.back() == '\t')) f.remove_suffix(1);
    out.push_back(f);
    if (c == std::string_view::npos) break;
    start = c + 1;
  }
  return out;
}

bool parse(std::string_view f, double& v) {
  if (f.empty()) return false;
  const auto r = std::from_chars(f.data(), f.data() + f.size(), v);
  if (r.ec == std::errc() && r.ptr == f.data() + f.size()) return true;
  // from_chars does not take "nan"/"inf" spellings everywhere; treat them as parsed non-finite values.
  std::string s(f);
  for (auto& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  if (s == "nan" || s == "-nan" || s == "inf" || s == "-inf" || s == "infinity") {
    v = s.find("nan") != std::string::npos ? NAN : (s[0] == '-' ? -INFINITY : INFINITY);
    return true;
  }
  return false;
}

}  // namespace

Result<LandmarkFile> read_landmark_csv(const std::string& path) {
  std::ifstream f(path);
  if (!f) return std::filesystem::exists(path) ? io_error(fmt::format("{}: cannot read", path))
                                              : not_found(fmt::format("{}: no such file", path));
  std::string line;
  if (!std::getline(f, line)) return data_loss(fmt::format("{}: empty file", path));
  std::vector<std::string> header;
  for (auto h : split(line)) header.emplace_back(h);
  std::map<std::string, std::size_t> col;
  for (std::size_t i = 0; i < header.size(); ++i) col[std::string(header[i])] = i;
  LandmarkFile out;
  std::array<std::size_t, 136> idx{};
  std::size_t frame_col = 0, conf_col = SIZE_MAX, succ_col = SIZE_MAX, ts_col = SIZE_MAX;
  if (col.count("x_0") && col.count("y_67")) {
    out.format = LandmarkFormat::kOpenFace;
    for (int i = 0; i < 68; ++i) {
      const auto x = col.find(fmt::format("x_{}", i)), y = col.find(fmt::format("y_{}", i));
      if (x == col.end() || y == col.end()) return data_loss(fmt::format("{}:1: OpenFace header lacks x_{}/y_{}", path, i, i));
      idx[2 * i] = x->second;
      idx[2 * i + 1] = y->second;
    }
    if (!col.count("frame")) return data_loss(fmt::format("{}:1: OpenFace header lacks 'frame'", path));
    frame_col = col["frame"];
    if (col.count("confidence")) conf_col = col["confidence"];
    if (col.count("success")) succ_col = col["success"];
    if (col.count("timestamp")) ts_col = col["timestamp"];
  } else if (col.count("x0") && col.count("y67")) {
    out.format = LandmarkFormat::kFaceApi;
    for (int i = 0; i < 68; ++i) {
      const auto x = col.find(fmt::format("x{}", i)), y = col.find(fmt::format("y{}", i));
      if (x == col.end() || y == col.end()) return data_loss(fmt::format("{}:1: header lacks x{}/y{}", path, i, i));
      idx[2 * i] = x->second;
      idx[2 * i + 1] = y->second;
    }
    frame_col = col.count("frame") ? col["frame"] : 0;
    if (col.count("score")) conf_col = col["score"];
  } else {
    return data_loss(fmt::format("{}:1: not a landmark CSV this reader knows (expected OpenFace's x_0..y_67 or "
                                 "face-api's x0..y67 columns)",
                                 path));
  }
  int lineno = 1;
  std::int64_t prev_frame = -1;
  double prev_ts = -1;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.empty() || line == "\r") continue;
    const auto fields = split(line);
    auto field = [&](std::size_t c) -> std::string_view { return c < fields.size() ? fields[c] : std::string_view(); };
    LandmarkRow r;
    double v = 0;
    if (!parse(field(frame_col), v) || !std::isfinite(v)) {
      return data_loss(fmt::format("{}:{}: bad frame number '{}'", path, lineno, field(frame_col)));
    }
    if (v < 0 || v > 1e12) return data_loss(fmt::format("{}:{}: frame number '{}' is out of range", path, lineno, field(frame_col)));
    r.frame = static_cast<std::int64_t>(v);
    if (r.frame <= prev_frame) return data_loss(fmt::format("{}:{}: frame {} does not follow frame {}", path, lineno, r.frame, prev_frame));
    prev_frame = r.frame;
    if (ts_col != SIZE_MAX) {
      if (!parse(field(ts_col), r.timestamp_s) || !std::isfinite(r.timestamp_s)) {
        return data_loss(fmt::format("{}:{}: bad timestamp '{}'", path, lineno, field(ts_col)));
      }
      // Seconds from the start, increasing (each row is one frame), and within the media clock's range.
      if (r.timestamp_s < 0 || r.timestamp_s > 1e9) {
        return data_loss(fmt::format("{}:{}: timestamp '{}' is out of range (0 to 1e9 s)", path, lineno, field(ts_col)));
      }
      if (prev_ts >= 0 && std::llround(r.timestamp_s * 1e6) <= std::llround(prev_ts * 1e6)) {  // µs, as the stream carries them
        return data_loss(fmt::format("{}:{}: timestamp {} s is not after the previous row's {} s", path, lineno, r.timestamp_s, prev_ts));
      }
      prev_ts = r.timestamp_s;
    }
    if (conf_col != SIZE_MAX && parse(field(conf_col), v) && std::isfinite(v)) r.confidence = static_cast<float>(std::clamp(v, 0.0, 1.0));
    r.success = true;
    if (succ_col != SIZE_MAX && parse(field(succ_col), v)) r.success = v != 0;
    // A frame without a face: every coordinate empty or NaN (face-api writes NaN with score 0). A frame
    // with only some of them missing or non-finite is corrupt.
    int missing = 0, first_bad = -1;
    for (int k = 0; k < 136; ++k) {
      const std::string_view fv = field(idx[static_cast<std::size_t>(k)]);
      if (!fv.empty() && !parse(fv, v)) {
        return data_loss(fmt::format("{}:{}: '{}' is not a number ({})", path, lineno, fv, header[idx[static_cast<std::size_t>(k)]]));
      }
      if (fv.empty() || !std::isfinite(v)) {
        missing++;
        if (first_bad < 0) first_bad = k;
        continue;
      }
      // Coordinates are pixels, kept as float: a finite double beyond float's range (1e300) would become inf.
      if (std::abs(v) > 1e7) {
        return data_loss(fmt::format("{}:{}: '{}' is out of range for a pixel coordinate ({})", path, lineno, fv, header[idx[static_cast<std::size_t>(k)]]));
      }
      r.points[static_cast<std::size_t>(k)] = static_cast<float>(v);
    }
    if (missing == 136) {
      r.success = false;
      r.points.fill(0.0f);
    } else if (missing > 0) {
      const std::string_view fv = field(idx[static_cast<std::size_t>(first_bad)]);
      return data_loss(fmt::format("{}:{}: non-finite landmark {} ({} = {})", path, lineno, first_bad / 2,
                                   header[idx[static_cast<std::size_t>(first_bad)]], fv.empty() ? "empty" : fv));
    }
    out.rows.push_back(r);
  }
  return out;
}

}  // namespace moodflow::face
