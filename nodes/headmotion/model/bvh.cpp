// BVH files and the head's pose relative to the torso (see bvh.hpp).
#include "headmotion/model/bvh.hpp"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdint>
#include <cmath>
#include <fstream>
#include <sstream>

namespace moodflow::headmotion {
namespace {

constexpr double kDeg = M_PI / 180.0;

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Whitespace-separated tokens with their line numbers (the hierarchy is free-form).
class Tokens {
 public:
  Tokens(const std::string& text, std::size_t end) : text_(text), end_(end) {}
  bool next(std::string& tok) {
    while (pos_ < end_ && std::isspace(static_cast<unsigned char>(text_[pos_]))) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
    if (pos_ >= end_) return false;
    const std::size_t b = pos_;
    while (pos_ < end_ && !std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    tok.assign(text_, b, pos_ - b);
    tok_line_ = line_;
    return true;
  }
  int line() const { return tok_line_; }

 private:
  const std::string& text_;
  std::size_t end_, pos_ = 0;
  int line_ = 1, tok_line_ = 1;
};

bool parse_double(const std::string& s, double& v) {
  const char* b = s.data();
  const char* e = b + s.size();
  auto [p, ec] = std::from_chars(b, e, v);
  return ec == std::errc() && p == e && std::isfinite(v);
}

std::string joint_list(const BvhFile& f) {
  std::string s;
  for (std::size_t i = 0; i < f.joints.size() && i < 40; ++i) s += (i ? ", " : "") + f.joints[i].name;
  if (f.joints.size() > 40) s += fmt::format(", … ({} joints)", f.joints.size());
  return s;
}

Eigen::Matrix3d axis_rotation(char axis, double deg) {
  const Eigen::Vector3d a = axis == 'X' ? Eigen::Vector3d::UnitX() : axis == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ();
  return Eigen::AngleAxisd(deg * kDeg, a).toRotationMatrix();
}

Eigen::Matrix3d local_rotation(const BvhJoint& j, const double* row) {
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  for (std::size_t k = 0; k < j.channels.size(); ++k)
    if (std::isupper(static_cast<unsigned char>(j.channels[k]))) r = r * axis_rotation(j.channels[k], row[j.first_channel + static_cast<int>(k)]);
  return r;
}

Eigen::Vector3d local_translation(const BvhJoint& j, const double* row) {
  Eigen::Vector3d t = j.offset;
  bool positioned = false;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < j.channels.size(); ++k) {
    const char c = j.channels[k];
    if (c == 'x' || c == 'y' || c == 'z') p[c - 'x'] = row[j.first_channel + static_cast<int>(k)], positioned = true;
  }
  // A position channel replaces the offset's component (the usual reading: the root's channels are its position).
  if (positioned) {
    for (std::size_t k = 0; k < j.channels.size(); ++k) {
      const char c = j.channels[k];
      if (c == 'x' || c == 'y' || c == 'z') t[c - 'x'] = p[c - 'x'];
    }
  }
  return t;
}

bool is_marker(const std::string& l) {
  for (const char* m : {"end", "top", "nub", "site", "tip"})
    if (l.find(m) != std::string::npos) return true;
  return false;
}

// The one joint whose lower-cased name equals `word`, else the one containing it that is no end marker.
Result<int> find_joint(const BvhFile& f, const std::string& word) {
  std::vector<int> exact, partial;
  for (std::size_t i = 0; i < f.joints.size(); ++i) {
    const std::string l = lower(f.joints[i].name);
    if (l == word) exact.push_back(static_cast<int>(i));
    else if (l.find(word) != std::string::npos && !is_marker(l)) partial.push_back(static_cast<int>(i));
  }
  const std::vector<int>& c = exact.empty() ? partial : exact;
  if (c.size() == 1) return c[0];
  if (c.empty()) return not_found("");
  std::string names;
  for (int i : c) names += fmt::format("{}'{}' (line {})", names.empty() ? "" : ", ", f.joints[static_cast<std::size_t>(i)].name, f.joints[static_cast<std::size_t>(i)].line);
  return invalid_argument(fmt::format("{}: the {} joint is ambiguous: {}; name one (--head/--torso); joints: {}", f.path, word, names, joint_list(f)));
}

Result<int> joint_named(const BvhFile& f, const std::string& name, const char* role) {
  for (std::size_t i = 0; i < f.joints.size(); ++i)
    if (lower(f.joints[i].name) == lower(name)) return static_cast<int>(i);
  return invalid_argument(fmt::format("{}: no joint named '{}' (the {}); joints: {}", f.path, name, role, joint_list(f)));
}

// Rest-pose global positions (offsets only).
std::vector<Eigen::Vector3d> rest_positions(const BvhFile& f) {
  std::vector<Eigen::Vector3d> p(f.joints.size());
  for (std::size_t i = 0; i < f.joints.size(); ++i) {
    const auto& j = f.joints[i];
    p[i] = (j.parent >= 0 ? p[static_cast<std::size_t>(j.parent)] : Eigen::Vector3d::Zero()) + j.offset;
  }
  return p;
}

// The principal axis (±x, ±y, ±z) nearest v.
Eigen::Vector3d nearest_axis(const Eigen::Vector3d& v) {
  Eigen::Index k;
  v.cwiseAbs().maxCoeff(&k);
  Eigen::Vector3d a = Eigen::Vector3d::Zero();
  a[k] = v[k] >= 0 ? 1 : -1;
  return a;
}

std::string axis_name(const Eigen::Vector3d& a) {
  for (int k = 0; k < 3; ++k)
    if (a[k] != 0) return fmt::format("{}{}", a[k] > 0 ? '+' : '-', static_cast<char>('x' + k));
  return "?";
}

// The lower-cased name of a left joint's right counterpart ("LeftArm" → "rightarm", "l_shoulder" → "r_shoulder",
// "LShoulder" → "rshoulder", "shoulder_l" → "shoulder_r"); empty when the name is not a left joint's.
std::string right_counterpart(const std::string& name) {
  const std::string l = lower(name);
  if (const auto at = l.find("left"); at != std::string::npos) return l.substr(0, at) + "right" + l.substr(at + 4);
  if (l.size() > 2 && l.rfind("l_", 0) == 0) return "r_" + l.substr(2);
  if (l.size() > 2 && l.substr(l.size() - 2) == "_l") return l.substr(0, l.size() - 2) + "_r";
  if (name.size() > 2 && name[0] == 'L' && std::isupper(static_cast<unsigned char>(name[1]))) return "r" + l.substr(1);
  return "";
}

}  // namespace

Eigen::Matrix3d rotation_from_ypr(double pitch_deg, double yaw_deg, double roll_deg) {
  return axis_rotation('Y', yaw_deg) * axis_rotation('X', pitch_deg) * axis_rotation('Z', roll_deg);
}

Eigen::Vector3d ypr_from_rotation(const Eigen::Matrix3d& r) {
  // Ry·Rx·Rz: r(1,2) = −sin(pitch), r(0,2) = sin(yaw)cos(pitch), r(2,2) = cos(yaw)cos(pitch),
  // r(1,0) = cos(pitch)sin(roll), r(1,1) = cos(pitch)cos(roll).
  const double pitch = std::asin(std::clamp(-r(1, 2), -1.0, 1.0));
  const double yaw = std::atan2(r(0, 2), r(2, 2));
  const double roll = std::atan2(r(1, 0), r(1, 1));
  return {pitch / kDeg, yaw / kDeg, roll / kDeg};
}

Result<BvhFile> read_bvh(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return not_found(path + ": cannot open");
  std::string text((std::istreambuf_iterator<char>(in)), {});
  BvhFile f;
  f.path = path;
  // The hierarchy ends at the MOTION keyword (at a line start).
  std::size_t motion = std::string::npos;
  for (std::size_t p = text.find("MOTION"); p != std::string::npos; p = text.find("MOTION", p + 1)) {
    const bool starts = p == 0 || text[p - 1] == '\n' || std::isspace(static_cast<unsigned char>(text[p - 1]));
    const bool ends = p + 6 >= text.size() || std::isspace(static_cast<unsigned char>(text[p + 6]));
    if (starts && ends) {
      motion = p;
      break;
    }
  }
  if (motion == std::string::npos) return invalid_argument(path + ": no MOTION section (not a BVH file?)");
  Tokens t(text, motion);
  std::string tok;
  auto at = [&](const std::string& what) { return invalid_argument(fmt::format("{}:{}: {}", path, t.line(), what)); };
  if (!t.next(tok) || tok != "HIERARCHY") return invalid_argument(path + ":1: expected HIERARCHY");
  std::vector<int> stack;  // open joints (−2 marks an End Site)
  std::string pending_name;
  int pending_line = 0;
  bool any_root = false;
  while (t.next(tok)) {
    if (tok == "ROOT" || tok == "JOINT") {
      if (tok == "ROOT" && !stack.empty()) return at("ROOT inside a joint");
      if (tok == "JOINT" && (stack.empty() || stack.back() < 0)) return at("JOINT outside a joint");
      if (!t.next(tok) || tok == "{") return at("a joint needs a name");
      pending_name = tok, pending_line = t.line();
      if (!t.next(tok) || tok != "{") return at(fmt::format("expected '{{' after joint '{}'", pending_name));
      BvhJoint j;
      j.name = pending_name;
      j.line = pending_line;
      j.parent = stack.empty() ? -1 : stack.back();
      j.first_channel = f.channels;
      if (j.parent < 0 && any_root) return at("a second ROOT: one skeleton per file is read");
      any_root = true;
      f.joints.push_back(j);
      stack.push_back(static_cast<int>(f.joints.size()) - 1);
    } else if (tok == "End") {
      if (stack.empty() || stack.back() < 0) return at("End Site outside a joint");
      if (!t.next(tok) || tok != "Site" || !t.next(tok) || tok != "{") return at("expected 'End Site {'");
      stack.push_back(-2);
    } else if (tok == "OFFSET") {
      if (stack.empty()) return at("OFFSET outside a joint");
      Eigen::Vector3d o;
      for (int k = 0; k < 3; ++k)
        if (!t.next(tok) || !parse_double(tok, o[k])) return at(fmt::format("OFFSET needs three numbers, got '{}'", tok));
      if (stack.back() >= 0) f.joints[static_cast<std::size_t>(stack.back())].offset = o;
    } else if (tok == "CHANNELS") {
      if (stack.empty() || stack.back() < 0) return at("CHANNELS outside a joint");
      int n = -1;
      if (!t.next(tok) || std::from_chars(tok.data(), tok.data() + tok.size(), n).ec != std::errc() || n < 0 || n > 6)
        return at(fmt::format("CHANNELS needs a count from 0 to 6, got '{}'", tok));
      auto& j = f.joints[static_cast<std::size_t>(stack.back())];
      if (!j.channels.empty()) return at(fmt::format("a second CHANNELS line for joint '{}'", j.name));
      j.first_channel = f.channels;
      for (int k = 0; k < n; ++k) {
        if (!t.next(tok)) return at("CHANNELS: fewer names than its count");
        const std::string l = lower(tok);
        if (l.size() != 9 || (l.substr(1) != "rotation" && l.substr(1) != "position") || l[0] < 'x' || l[0] > 'z')
          return at(fmt::format("unknown channel '{}' (expected Xposition … Zrotation)", tok));
        const char c = l.substr(1) == "rotation" ? static_cast<char>(std::toupper(static_cast<unsigned char>(l[0]))) : l[0];
        if (j.channels.find(c) != std::string::npos) return at(fmt::format("channel '{}' twice in joint '{}'", tok, j.name));
        j.channels += c;
      }
      f.channels += n;
      if (f.channels > 60000) return at("more than 60000 channels");
    } else if (tok == "}") {
      if (stack.empty()) return at("'}' without a joint");
      stack.pop_back();
    } else {
      return at(fmt::format("unexpected '{}' in the hierarchy", tok));
    }
  }
  if (!stack.empty()) return at("the hierarchy ends inside a joint (a '}' is missing)");
  if (f.joints.empty()) return invalid_argument(path + ": no ROOT joint");

  // The motion: line by line.
  int line = 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(motion), '\n'));
  // Lines of the motion section, read in place (no copy of the file's largest part).
  std::size_t pos = motion;
  std::string l;
  auto next_line = [&](std::string& out) {
    if (pos >= text.size()) return false;
    const std::size_t e = std::min(text.find('\n', pos), text.size());
    out.assign(text, pos, e - pos);
    pos = e + 1;
    return true;
  };
  next_line(l);  // MOTION
  int frames = -1;
  while (next_line(l)) {
    ++line;
    std::string_view v(l);
    while (!v.empty() && std::isspace(static_cast<unsigned char>(v.front()))) v.remove_prefix(1);
    if (v.empty()) continue;
    if (v.rfind("Frames:", 0) == 0) {
      const std::string s(v.substr(7));
      std::istringstream is(s);
      if (!(is >> frames) || frames < 1) return invalid_argument(fmt::format("{}:{}: 'Frames:' needs a positive count", path, line));
    } else if (v.rfind("Frame Time:", 0) == 0) {
      const std::string s(v.substr(11));
      std::istringstream is(s);
      if (!(is >> f.frame_time) || !(f.frame_time > 0) || !std::isfinite(f.frame_time))
        return invalid_argument(fmt::format("{}:{}: 'Frame Time:' needs a positive number of seconds", path, line));
      break;
    } else {
      return invalid_argument(fmt::format("{}:{}: expected 'Frames:' and 'Frame Time:', got '{}'", path, line, l.substr(0, 60)));
    }
  }
  if (frames < 1 || !(f.frame_time > 0)) return invalid_argument(fmt::format("{}:{}: needs 'Frames:' and 'Frame Time:'", path, line));
  // Frame times are usually written rounded (0.033333 for 30 fps, 0.008333 for 120): a rate within 0.01 fps of a
  // whole number is taken as that number, so a minute of motion does not drift from its audio (0.6 ms at 0.033333).
  if (const double rate = 1.0 / f.frame_time, whole = std::round(rate); whole >= 1 && std::abs(rate - whole) < 0.01) f.frame_time = 1.0 / whole;
  if (static_cast<double>(frames) * std::max(1, f.channels) > 4e8) return invalid_argument(fmt::format("{}: {} frames × {} channels is too large", path, frames, f.channels));
  // Rows for the frames the file can hold (a line each), not for what its header announces: a broken count must
  // not allocate gigabytes before the shortfall is found.
  const std::size_t rest = pos;
  const auto lines_left = static_cast<std::int64_t>(std::count(text.begin() + static_cast<std::ptrdiff_t>(std::min(rest, text.size())), text.end(), '\n')) + 1;
  f.values.resize(static_cast<Eigen::Index>(std::min<std::int64_t>(frames, lines_left)), f.channels);
  f.first_frame_line = line + 1;
  for (int r = 0; r < frames; ++r) {
    if (r >= f.values.rows() || !next_line(l)) return invalid_argument(fmt::format("{}: {} frames announced, {} present", path, frames, r));
    ++line;
    const char* p = l.data();
    const char* e = p + l.size();
    int c = 0;
    while (true) {
      while (p < e && std::isspace(static_cast<unsigned char>(*p))) ++p;
      if (p >= e) break;
      double x;
      auto [q, ec] = std::from_chars(p, e, x);
      if (ec != std::errc() || (q < e && !std::isspace(static_cast<unsigned char>(*q))) || !std::isfinite(x)) {
        const char* w = p;
        while (w < e && !std::isspace(static_cast<unsigned char>(*w))) ++w;
        return invalid_argument(fmt::format("{}:{}: frame {}: '{}' is not a finite number", path, line, r, std::string(p, w)));
      }
      if (c >= f.channels) return invalid_argument(fmt::format("{}:{}: frame {}: more values than the hierarchy's {} channels", path, line, r, f.channels));
      f.values(r, c++) = x;
      p = q;
    }
    if (c != f.channels) return invalid_argument(fmt::format("{}:{}: frame {}: {} values, the hierarchy has {} channels", path, line, r, c, f.channels));
  }
  return f;
}

Result<BvhHeadPoses> head_pose_from_bvh(const BvhFile& f, const BvhHeadOptions& o) {
  BvhHeadPoses out;
  // The head.
  int head = -1;
  if (!o.head.empty()) {
    auto h = joint_named(f, o.head, "head");
    if (!h) return h.status();
    head = *h;
  } else {
    auto h = find_joint(f, "head");
    if (!h && h.status().code() != StatusCode::kNotFound) return h.status();
    if (!h) h = find_joint(f, "neck");
    if (!h && h.status().code() != StatusCode::kNotFound) return h.status();
    if (!h) return invalid_argument(fmt::format("{}: no joint named Head or Neck (name one with --head); joints: {}", f.path, joint_list(f)));
    head = *h;
  }
  const BvhJoint& hj = f.joints[static_cast<std::size_t>(head)];
  if (hj.channels.empty()) return invalid_argument(fmt::format("{}:{}: the head joint '{}' has no channels", f.path, hj.line, hj.name));
  // The torso: named, else the nearest spine/chest ancestor. None for a head at the root.
  int torso = -1;
  if (!o.torso.empty()) {
    auto tj = joint_named(f, o.torso, "torso");
    if (!tj) return tj.status();
    torso = *tj;
    bool ancestor = false;
    for (int a = hj.parent; a >= 0; a = f.joints[static_cast<std::size_t>(a)].parent) ancestor |= a == torso;
    if (!ancestor) return invalid_argument(fmt::format("{}: the torso joint '{}' is not above the head '{}'", f.path, o.torso, hj.name));
  } else if (hj.parent >= 0) {
    for (int a = hj.parent; a >= 0 && torso < 0; a = f.joints[static_cast<std::size_t>(a)].parent) {
      const std::string l = lower(f.joints[static_cast<std::size_t>(a)].name);
      if (l.find("spine") != std::string::npos || l.find("chest") != std::string::npos || l.find("torso") != std::string::npos) torso = a;
    }
    if (torso < 0) {
      std::string chain;
      for (int a = hj.parent; a >= 0; a = f.joints[static_cast<std::size_t>(a)].parent) chain += (chain.empty() ? "" : " ← ") + f.joints[static_cast<std::size_t>(a)].name;
      return invalid_argument(fmt::format("{}: no torso joint above the head '{}' (no spine/chest ancestor among {}); name one with --torso; joints: {}",
                                          f.path, hj.name, chain, joint_list(f)));
    }
  }
  out.head = hj.name;
  out.torso = torso >= 0 ? f.joints[static_cast<std::size_t>(torso)].name : "";
  // The chain from the torso's child down to the head.
  std::vector<int> chain;
  for (int a = head; a >= 0 && a != torso; a = f.joints[static_cast<std::size_t>(a)].parent) chain.push_back(a);
  std::reverse(chain.begin(), chain.end());
  // The path from the root to the head (positions).
  std::vector<int> to_head;
  for (int a = head; a >= 0; a = f.joints[static_cast<std::size_t>(a)].parent) to_head.push_back(a);
  std::reverse(to_head.begin(), to_head.end());

  // Body frame.
  const auto rest = rest_positions(f);
  Eigen::Vector3d up = Eigen::Vector3d::UnitY(), left = Eigen::Vector3d::UnitX(), forward;
  const double height = (rest[static_cast<std::size_t>(head)] - rest[0]).norm();
  if (head != 0 && height > 0) up = nearest_axis(rest[static_cast<std::size_t>(head)] - rest[0]);
  bool found_left = false;
  for (std::size_t i = 0; i < f.joints.size() && !found_left; ++i) {
    const std::string mirror = right_counterpart(f.joints[i].name);
    if (mirror.empty()) continue;
    for (std::size_t k = 0; k < f.joints.size(); ++k) {
      if (lower(f.joints[k].name) != mirror) continue;
      const Eigen::Vector3d d = rest[i] - rest[k];
      const Eigen::Vector3d perp = d - d.dot(up) * up;
      if (perp.norm() > 1e-9) left = nearest_axis(perp), found_left = true;
      break;
    }
  }
  if (!o.forward.empty()) {
    const std::string fw = lower(o.forward);
    if (fw != "+x" && fw != "-x" && fw != "+z" && fw != "-z" && fw != "+y" && fw != "-y")
      return invalid_argument(fmt::format("forward axis '{}': expected +x, -x, +y, -y, +z or -z", o.forward));
    forward = Eigen::Vector3d::Zero();
    forward[fw[1] - 'x'] = fw[0] == '+' ? 1 : -1;
    if (std::abs(forward.dot(up)) > 0.5) return invalid_argument(fmt::format("{}: forward axis {} is the skeleton's up axis", f.path, o.forward));
    left = up.cross(forward);
    out.forward = axis_name(forward) + " (given)";
  } else if (found_left) {
    forward = left.cross(up);
    out.forward = axis_name(forward) + " (from the skeleton's left and right joints)";
  } else {
    forward = nearest_axis(Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitZ().dot(up) * up + 1e-12 * Eigen::Vector3d::UnitX());
    if (std::abs(forward.dot(up)) > 0.5) forward = Eigen::Vector3d::UnitX();
    left = up.cross(forward);
    out.forward = axis_name(forward) + " (assumed: no left/right joints)";
  }
  Eigen::Matrix3d body;  // columns: the body's left, up, forward in skeleton coordinates
  body.col(0) = left, body.col(1) = up, body.col(2) = forward;

  // Units.
  double to_metres = 1;
  if (!o.units.empty()) {
    const std::string u = lower(o.units);
    if (u == "m") to_metres = 1;
    else if (u == "cm") to_metres = 0.01;
    else if (u == "mm") to_metres = 0.001;
    else if (u == "in") to_metres = 0.0254;
    else return invalid_argument(fmt::format("units '{}': expected m, cm, mm or in", o.units));
    out.units = u + " (given)";
  } else if (head == 0 || height <= 0) {
    out.units = "as written (a head-only file)";
  } else {
    to_metres = height < 3 ? 1 : height < 300 ? 0.01 : 0.001;
    out.units = fmt::format("{} (the root-to-head height {:.3g} read so)", height < 3 ? "m" : height < 300 ? "cm" : "mm", height);
  }

  const Eigen::Index n = f.values.rows();
  out.times.reserve(static_cast<std::size_t>(n));
  out.poses.reserve(static_cast<std::size_t>(n));
  for (Eigen::Index r = 0; r < n; ++r) {
    const Eigen::RowVectorXd row = f.values.row(r);
    Eigen::Matrix3d rel = Eigen::Matrix3d::Identity();
    for (int j : chain) rel = rel * local_rotation(f.joints[static_cast<std::size_t>(j)], row.data());
    const Eigen::Vector3d ang = ypr_from_rotation(body.transpose() * rel * body);
    Eigen::Matrix3d g = Eigen::Matrix3d::Identity();
    Eigen::Vector3d pos = Eigen::Vector3d::Zero();
    for (int j : to_head) {
      const auto& jj = f.joints[static_cast<std::size_t>(j)];
      pos = pos + g * local_translation(jj, row.data());
      g = g * local_rotation(jj, row.data());
    }
    const Eigen::Vector3d p = body.transpose() * pos * to_metres;
    Eigen::Matrix<double, 1, 6> pose;
    pose << ang[0], ang[1], ang[2], p[0], p[1], p[2];
    out.times.push_back(static_cast<double>(r) * f.frame_time);
    out.poses.push_back(pose);
  }
  return out;
}

}  // namespace moodflow::headmotion
