// glTF animation export and the reference head (see gltf_animation.hpp).
#include "output/model/gltf_animation.hpp"

#include <fmt/format.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <sstream>

#include "common/binary_file.hpp"

#include "common/rig.hpp"

namespace moodflow::output {
namespace {

// Appends raw bytes to buffer 0 (4-byte aligned) and returns a new buffer view over them.
int add_view(tinygltf::Model& m, const void* data, std::size_t bytes, int target = 0) {
  if (m.buffers.empty()) m.buffers.emplace_back();
  auto& buf = m.buffers[0].data;
  while (buf.size() % 4 != 0) buf.push_back(0);
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = buf.size();
  v.byteLength = bytes;
  if (target != 0) v.target = target;
  const auto* p = static_cast<const unsigned char*>(data);
  buf.insert(buf.end(), p, p + bytes);
  m.bufferViews.push_back(v);
  return static_cast<int>(m.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& m, int view, int component, int type, std::size_t count, std::vector<double> min = {},
                 std::vector<double> max = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.byteOffset = 0;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.minValues = std::move(min);
  a.maxValues = std::move(max);
  m.accessors.push_back(a);
  return static_cast<int>(m.accessors.size()) - 1;
}

int add_floats(tinygltf::Model& m, const std::vector<float>& v, int type, int components, bool minmax, int target = 0) {
  std::vector<double> lo, hi;
  if (minmax) {
    lo.assign(static_cast<std::size_t>(components), 1e30);
    hi.assign(static_cast<std::size_t>(components), -1e30);
    for (std::size_t i = 0; i < v.size(); ++i) {
      const std::size_t c = i % static_cast<std::size_t>(components);
      lo[c] = std::min(lo[c], static_cast<double>(v[i]));
      hi[c] = std::max(hi[c], static_cast<double>(v[i]));
    }
  }
  const int view = add_view(m, v.data(), v.size() * sizeof(float), target);
  return add_accessor(m, view, TINYGLTF_COMPONENT_TYPE_FLOAT, type, v.size() / static_cast<std::size_t>(components), lo, hi);
}

// ---- The reference head ------------------------------------------------------------------------------------------

constexpr float kA = 0.075f, kB = 0.10f, kC = 0.085f;  // ellipsoid radii (m): width, height, depth
constexpr int kLon = 96, kLat = 64;

struct Blob {
  float cx, cy, rx, ry;  // centre and radii on the face (x: the character's left is +x; y up), m
  float dx, dy, dz;      // displacement at the centre, m
};

struct Target {
  const char* name;
  std::vector<Blob> blobs;
};

// Each ARKit channel as one or more Gaussian displacements of the front of the head. "Left" is the character's left
// (+x, the viewer's right); the right side mirrors it.
std::vector<Target> arkit_targets() {
  std::vector<Target> t;
  auto side = [&](const char* left, const char* right, std::vector<Blob> b) {
    t.push_back({left, b});
    for (Blob& x : b) x.cx = -x.cx, x.dx = -x.dx;
    t.push_back({right, b});
  };
  auto eye = [&](const char* l, const char* r, Blob b) { side(l, r, {b}); };
  // Eyes (centre ±0.030, 0.015).
  eye("eyeBlinkLeft", "eyeBlinkRight", {0.030f, 0.022f, 0.016f, 0.007f, 0, -0.009f, 0.002f});
  eye("eyeLookDownLeft", "eyeLookDownRight", {0.030f, 0.015f, 0.011f, 0.007f, 0, -0.003f, 0});
  eye("eyeLookInLeft", "eyeLookInRight", {0.030f, 0.015f, 0.011f, 0.007f, -0.003f, 0, 0});
  eye("eyeLookOutLeft", "eyeLookOutRight", {0.030f, 0.015f, 0.011f, 0.007f, 0.003f, 0, 0});
  eye("eyeLookUpLeft", "eyeLookUpRight", {0.030f, 0.015f, 0.011f, 0.007f, 0, 0.003f, 0});
  eye("eyeSquintLeft", "eyeSquintRight", {0.030f, 0.008f, 0.016f, 0.005f, 0, 0.004f, 0.001f});
  eye("eyeWideLeft", "eyeWideRight", {0.030f, 0.024f, 0.016f, 0.006f, 0, 0.004f, 0.001f});
  // Jaw.
  t.push_back({"jawForward", {{0, -0.078f, 0.045f, 0.030f, 0, 0, 0.008f}}});
  side("jawLeft", "jawRight", {{0, -0.078f, 0.045f, 0.030f, 0.008f, 0, 0}});
  t.push_back({"jawOpen", {{0, -0.085f, 0.050f, 0.035f, 0, -0.018f, -0.004f}}});
  // Mouth (centre 0, −0.045; corners ±0.025).
  t.push_back({"mouthClose", {{0, -0.052f, 0.025f, 0.007f, 0, 0.006f, 0}}});
  t.push_back({"mouthFunnel", {{0, -0.045f, 0.028f, 0.014f, 0, 0, 0.008f}, {0.025f, -0.045f, 0.008f, 0.008f, -0.005f, 0, 0}, {-0.025f, -0.045f, 0.008f, 0.008f, 0.005f, 0, 0}}});
  t.push_back({"mouthPucker", {{0, -0.045f, 0.022f, 0.012f, 0, 0, 0.010f}, {0.025f, -0.045f, 0.008f, 0.008f, -0.008f, 0, 0}, {-0.025f, -0.045f, 0.008f, 0.008f, 0.008f, 0, 0}}});
  side("mouthLeft", "mouthRight", {{0, -0.045f, 0.030f, 0.012f, 0.008f, 0, 0}});
  side("mouthSmileLeft", "mouthSmileRight", {{0.025f, -0.045f, 0.010f, 0.010f, 0.004f, 0.007f, -0.002f}});
  side("mouthFrownLeft", "mouthFrownRight", {{0.025f, -0.047f, 0.010f, 0.010f, 0.001f, -0.006f, 0}});
  side("mouthDimpleLeft", "mouthDimpleRight", {{0.030f, -0.045f, 0.008f, 0.008f, 0.002f, 0, -0.004f}});
  side("mouthStretchLeft", "mouthStretchRight", {{0.025f, -0.046f, 0.012f, 0.010f, 0.007f, -0.002f, -0.001f}});
  t.push_back({"mouthRollLower", {{0, -0.053f, 0.022f, 0.005f, 0, 0.002f, -0.004f}}});
  t.push_back({"mouthRollUpper", {{0, -0.038f, 0.022f, 0.005f, 0, -0.002f, -0.004f}}});
  t.push_back({"mouthShrugLower", {{0, -0.055f, 0.020f, 0.008f, 0, 0.004f, 0.002f}}});
  t.push_back({"mouthShrugUpper", {{0, -0.037f, 0.020f, 0.006f, 0, 0.003f, 0.001f}}});
  side("mouthPressLeft", "mouthPressRight", {{0.012f, -0.045f, 0.010f, 0.006f, 0, 0, -0.003f}});
  side("mouthLowerDownLeft", "mouthLowerDownRight", {{0.010f, -0.053f, 0.010f, 0.006f, 0, -0.006f, 0}});
  side("mouthUpperUpLeft", "mouthUpperUpRight", {{0.010f, -0.037f, 0.010f, 0.006f, 0, 0.005f, 0}});
  // Brows, cheeks, nose, tongue.
  side("browDownLeft", "browDownRight", {{0.030f, 0.037f, 0.020f, 0.007f, 0, -0.006f, 0.001f}});
  t.push_back({"browInnerUp", {{0.012f, 0.036f, 0.010f, 0.008f, 0, 0.007f, 0}, {-0.012f, 0.036f, 0.010f, 0.008f, 0, 0.007f, 0}}});
  side("browOuterUpLeft", "browOuterUpRight", {{0.045f, 0.035f, 0.012f, 0.008f, 0, 0.007f, 0}});
  t.push_back({"cheekPuff", {{0.045f, -0.035f, 0.018f, 0.018f, 0.008f, 0, 0.006f}, {-0.045f, -0.035f, 0.018f, 0.018f, -0.008f, 0, 0.006f}}});
  side("cheekSquintLeft", "cheekSquintRight", {{0.042f, -0.005f, 0.014f, 0.010f, 0, 0.005f, 0.002f}});
  side("noseSneerLeft", "noseSneerRight", {{0.010f, -0.005f, 0.008f, 0.008f, 0.002f, 0.004f, 0.001f}});
  t.push_back({"tongueOut", {{0, -0.050f, 0.012f, 0.006f, 0, -0.004f, 0.012f}}});
  return t;
}

float sq(float v) { return v * v; }

// Vertex colour of the painted face at a front point (x, y).
std::array<float, 3> paint(float x, float y, float z) {
  std::array<float, 3> c{0.93f, 0.76f, 0.65f};
  if (z <= 0) return {0.30f, 0.20f, 0.14f};  // hair at the back
  if (y > 0.068f) return {0.30f, 0.20f, 0.14f};
  const float ex = std::abs(x) - 0.030f, ey = y - 0.015f;
  if (sq(ex / 0.013f) + sq(ey / 0.0075f) < 1) c = {0.97f, 0.97f, 0.97f};
  if (sq(ex) + sq(ey) < sq(0.0048f)) c = {0.25f, 0.16f, 0.08f};
  const float by = 0.036f + 0.004f * (1 - sq((std::abs(x) - 0.030f) / 0.02f));
  if (std::abs(x) > 0.012f && std::abs(x) < 0.049f && std::abs(y - by) < 0.0028f) c = {0.30f, 0.20f, 0.14f};
  const float my = y + 0.045f;
  if (sq(x / 0.026f) + sq(my / 0.0095f) < 1) c = std::abs(my) < 0.0013f ? std::array<float, 3>{0.35f, 0.08f, 0.08f} : std::array<float, 3>{0.78f, 0.32f, 0.32f};
  return c;
}

void build_reference_head(tinygltf::Model& m, int& head_node) {
  std::vector<float> pos, nrm, col;
  std::vector<std::uint16_t> idx;
  for (int i = 0; i <= kLat; ++i) {
    const float phi = std::numbers::pi_v<float> * (static_cast<float>(i) / kLat - 0.5f);
    for (int j = 0; j <= kLon; ++j) {
      const float th = 2 * std::numbers::pi_v<float> * (static_cast<float>(j) / kLon - 0.5f);
      float x = kA * std::cos(phi) * std::sin(th), y = kB * std::sin(phi), z = kC * std::cos(phi) * std::cos(th);
      // Nose: a bump pushed outward along the normal.
      const float bump = 0.014f * std::exp(-(sq(x / 0.009f) + sq((y + 0.010f) / 0.016f)) / 2) * (z > 0 ? 1.0f : 0.0f);
      float nx = x / (kA * kA), ny = y / (kB * kB), nz = z / (kC * kC);
      const float nl = std::sqrt(nx * nx + ny * ny + nz * nz);
      nx /= nl, ny /= nl, nz /= nl;
      x += bump * nx, y += bump * ny, z += bump * nz;
      pos.insert(pos.end(), {x, y, z});
      nrm.insert(nrm.end(), {nx, ny, nz});
      const auto c = paint(x, y, z);
      col.insert(col.end(), c.begin(), c.end());
    }
  }
  for (int i = 0; i < kLat; ++i)
    for (int j = 0; j < kLon; ++j) {
      const auto a = static_cast<std::uint16_t>(i * (kLon + 1) + j), b = static_cast<std::uint16_t>(a + 1),
                 c = static_cast<std::uint16_t>(a + kLon + 1), d = static_cast<std::uint16_t>(c + 1);
      idx.insert(idx.end(), {a, b, d, a, d, c});  // counter-clockwise seen from outside
    }
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.attributes["POSITION"] = add_floats(m, pos, TINYGLTF_TYPE_VEC3, 3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
  prim.attributes["NORMAL"] = add_floats(m, nrm, TINYGLTF_TYPE_VEC3, 3, false, TINYGLTF_TARGET_ARRAY_BUFFER);
  prim.attributes["COLOR_0"] = add_floats(m, col, TINYGLTF_TYPE_VEC3, 3, false, TINYGLTF_TARGET_ARRAY_BUFFER);
  const int iv = add_view(m, idx.data(), idx.size() * sizeof(std::uint16_t), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
  prim.indices = add_accessor(m, iv, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, idx.size());
  // Morph targets: sparse position offsets (only the vertices a target moves).
  const std::size_t nv = pos.size() / 3;
  std::vector<tinygltf::Value> names;
  for (const Target& t : arkit_targets()) {
    std::vector<std::uint16_t> si;
    std::vector<float> sv;
    std::vector<double> lo(3, 0.0), hi(3, 0.0);
    for (std::size_t v = 0; v < nv; ++v) {
      const float x = pos[3 * v], y = pos[3 * v + 1], z = pos[3 * v + 2];
      if (z <= 0) continue;
      const float front = std::min(1.0f, z / (0.5f * kC));
      float d[3] = {0, 0, 0};
      for (const Blob& b : t.blobs) {
        const float w = front * std::exp(-(sq((x - b.cx) / b.rx) + sq((y - b.cy) / b.ry)) / 2);
        d[0] += w * b.dx, d[1] += w * b.dy, d[2] += w * b.dz;
      }
      if (std::abs(d[0]) + std::abs(d[1]) + std::abs(d[2]) < 2e-5f) continue;
      si.push_back(static_cast<std::uint16_t>(v));
      for (int k = 0; k < 3; ++k) sv.push_back(d[k]), lo[static_cast<std::size_t>(k)] = std::min(lo[static_cast<std::size_t>(k)], static_cast<double>(d[k])),
                                  hi[static_cast<std::size_t>(k)] = std::max(hi[static_cast<std::size_t>(k)], static_cast<double>(d[k]));
    }
    tinygltf::Accessor a;
    a.bufferView = -1;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.type = TINYGLTF_TYPE_VEC3;
    a.count = nv;
    a.minValues = lo;
    a.maxValues = hi;
    a.sparse.isSparse = true;
    a.sparse.count = static_cast<int>(si.size());
    a.sparse.indices.bufferView = add_view(m, si.data(), si.size() * sizeof(std::uint16_t));
    a.sparse.indices.byteOffset = 0;
    a.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
    a.sparse.values.bufferView = add_view(m, sv.data(), sv.size() * sizeof(float));
    a.sparse.values.byteOffset = 0;
    m.accessors.push_back(a);
    prim.targets.push_back({{"POSITION", static_cast<int>(m.accessors.size()) - 1}});
    names.emplace_back(std::string(t.name));
  }
  tinygltf::Material mat;
  mat.name = "skin";
  mat.pbrMetallicRoughness.baseColorFactor = {1, 1, 1, 1};
  mat.pbrMetallicRoughness.metallicFactor = 0.0;
  mat.pbrMetallicRoughness.roughnessFactor = 0.8;
  m.materials.push_back(mat);
  prim.material = 0;
  tinygltf::Mesh mesh;
  mesh.name = "head";
  mesh.primitives.push_back(prim);
  mesh.weights.assign(names.size(), 0.0);
  tinygltf::Value::Object extras;
  extras["targetNames"] = tinygltf::Value(names);
  mesh.extras = tinygltf::Value(extras);
  m.meshes.push_back(mesh);
  tinygltf::Node head;
  head.name = "Head";
  head.mesh = 0;
  head.translation = {0, 1.6, 0};
  m.nodes.push_back(head);
  head_node = 0;
  tinygltf::Scene scene;
  scene.name = "moodflow reference head";
  scene.nodes = {0};
  m.scenes.push_back(scene);
  m.defaultScene = 0;
  m.asset.version = "2.0";
  m.asset.generator = "moodflow gltf_export";
}

std::vector<std::string> target_names(const tinygltf::Mesh& mesh) {
  std::vector<std::string> out;
  if (mesh.extras.Has("targetNames")) {
    const auto& n = mesh.extras.Get("targetNames");
    for (std::size_t i = 0; i < n.ArrayLen(); ++i) out.push_back(n.Get(static_cast<int>(i)).IsString() ? n.Get(static_cast<int>(i)).Get<std::string>() : "");
  }
  std::size_t targets = 0;
  for (const auto& p : mesh.primitives) targets = std::max(targets, p.targets.size());
  out.resize(targets);
  return out;
}

// The head node of a loaded character: the VRM humanoid's head bone (0.x or 1.0), else a node named like a head.
int find_head(const tinygltf::Model& m) {
  const auto valid = [&](int n) { return n >= 0 && static_cast<std::size_t>(n) < m.nodes.size(); };  // a bone may name no node
  if (auto it = m.extensions.find("VRM"); it != m.extensions.end() && it->second.Has("humanoid")) {
    const auto& bones = it->second.Get("humanoid").Get("humanBones");
    for (std::size_t i = 0; i < bones.ArrayLen(); ++i) {
      const auto& b = bones.Get(static_cast<int>(i));
      if (b.Has("bone") && b.Get("bone").IsString() && b.Get("bone").Get<std::string>() == "head" && b.Has("node") && b.Get("node").IsInt() &&
          valid(b.Get("node").Get<int>()))
        return b.Get("node").Get<int>();
    }
  }
  if (auto it = m.extensions.find("VRMC_vrm"); it != m.extensions.end() && it->second.Has("humanoid")) {
    const auto& h = it->second.Get("humanoid").Get("humanBones");
    if (h.Has("head") && h.Get("head").Has("node") && h.Get("head").Get("node").IsInt() && valid(h.Get("head").Get("node").Get<int>()))
      return h.Get("head").Get("node").Get<int>();
  }
  for (std::size_t i = 0; i < m.nodes.size(); ++i) {
    const std::string k = channel_key(m.nodes[i].name);
    if (k == "head" || (k.size() > 4 && k.ends_with("head") && k.find("top") == std::string::npos)) return static_cast<int>(i);
  }
  return -1;
}

std::array<double, 4> qmul(const std::array<double, 4>& a, const std::array<double, 4>& b) {  // x, y, z, w
  return {a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1], a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
          a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3], a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2]};
}

// .glb and .vrm files are binary glTF; .gltf is JSON.
bool is_binary_name(const std::string& p) {
  auto ends = [&p](const char* e) { return p.size() >= std::strlen(e) && p.compare(p.size() - std::strlen(e), std::string::npos, e) == 0; };
  return ends(".glb") || ends(".vrm");
}

bool no_image_load(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) { return true; }
bool no_image_write(const std::string*, const std::string*, const tinygltf::Image*, bool, std::string*, void*) { return false; }

}  // namespace

std::array<float, 4> head_rotation(double pitch_deg, double yaw_deg, double roll_deg) {
  const double d = std::numbers::pi / 180.0;
  const double x = 0.5 * pitch_deg * d, y = -0.5 * yaw_deg * d, z = -0.5 * roll_deg * d;
  const std::array<double, 4> qy{0, std::sin(y), 0, std::cos(y)}, qx{std::sin(x), 0, 0, std::cos(x)}, qz{0, 0, std::sin(z), std::cos(z)};
  const auto q = qmul(qmul(qy, qx), qz);
  return {static_cast<float>(q[0]), static_cast<float>(q[1]), static_cast<float>(q[2]), static_cast<float>(q[3])};
}

std::vector<std::string> reference_head_targets() {
  std::vector<std::string> out;
  for (const Target& t : arkit_targets()) out.emplace_back(t.name);
  return out;
}

Result<ExportSummary> write_gltf_animation(const AnimationTrack& track, const std::string& rig_path, const std::string& out_path,
                                           const std::string& name) {
  auto enc = encode_gltf_animation(track, rig_path, is_binary_name(out_path), name, out_path);
  if (!enc) return enc.status();
  if (Status st = write_file_atomically(out_path, enc->bytes, out_path + ": "); !st.is_ok()) return st;
  return enc->summary;
}

Result<EncodedAnimation> encode_gltf_animation(const AnimationTrack& track, const std::string& rig_path, bool binary,
                                               const std::string& name, const std::string& out_path) {
  const std::size_t frames = track.times.size(), nc = track.channels.size();
  if (frames == 0) return invalid_argument(out_path + ": no frames to write");
  if (track.weights.size() != frames * nc) return invalid_argument(out_path + ": weights do not match frames × channels");
  if (!track.rotations.empty() && track.rotations.size() != frames) return invalid_argument(out_path + ": rotations do not match frames");
  for (std::size_t i = 1; i < frames; ++i)
    if (!(track.times[i] > track.times[i - 1])) return invalid_argument(fmt::format("{}: times not increasing at frame {}", out_path, i));
  tinygltf::Model m;
  tinygltf::TinyGLTF gltf;
  gltf.SetImageLoader(no_image_load, nullptr);
  gltf.SetImageWriter(no_image_write, nullptr);
  int head = -1;
  if (rig_path.empty()) {
    build_reference_head(m, head);
  } else {
    std::string err, warn;
    if (!(is_binary_name(rig_path) ? gltf.LoadBinaryFromFile(&m, &err, &warn, rig_path) : gltf.LoadASCIIFromFile(&m, &err, &warn, rig_path)))
      return invalid_argument(rig_path + ": not a readable glTF/VRM file: " + (err.empty() ? warn : err));
    head = find_head(m);
  }
  ExportSummary sum;
  std::vector<bool> used(nc, false);
  tinygltf::Animation anim;
  anim.name = name;
  const int t_acc = add_floats(m, track.times, TINYGLTF_TYPE_SCALAR, 1, true);
  auto animate = [&](int node, const char* path, int output) {
    tinygltf::AnimationSampler s;
    s.input = t_acc;
    s.output = output;
    s.interpolation = "LINEAR";
    anim.samplers.push_back(s);
    tinygltf::AnimationChannel ch;
    ch.sampler = static_cast<int>(anim.samplers.size()) - 1;
    ch.target_node = node;
    ch.target_path = path;
    anim.channels.push_back(ch);
  };
  std::vector<std::string> keys;
  for (const auto& c : track.channels) keys.push_back(channel_key(c));
  for (std::size_t n = 0; n < m.nodes.size(); ++n) {
    const int mi = m.nodes[n].mesh;
    if (mi < 0 || static_cast<std::size_t>(mi) >= m.meshes.size()) continue;
    const auto tn = target_names(m.meshes[static_cast<std::size_t>(mi)]);
    if (tn.empty()) continue;
    std::vector<int> map(tn.size(), -1);
    for (std::size_t t = 0; t < tn.size(); ++t) {
      const std::string k = channel_key(tn[t]);
      for (std::size_t c = 0; c < nc; ++c)
        if (!k.empty() && keys[c] == k) map[t] = static_cast<int>(c), used[c] = true;
      sum.morph_targets++;
      if (map[t] >= 0) sum.matched++;
    }
    std::vector<float> w(frames * tn.size(), 0.0f);
    for (std::size_t f = 0; f < frames; ++f)
      for (std::size_t t = 0; t < tn.size(); ++t)
        if (map[t] >= 0) {
          const float v = track.weights[f * nc + static_cast<std::size_t>(map[t])];
          w[f * tn.size() + t] = std::isfinite(v) ? v : 0.0f;
        }
    animate(static_cast<int>(n), "weights", add_floats(m, w, TINYGLTF_TYPE_SCALAR, 1, false));
  }
  for (std::size_t c = 0; c < nc; ++c)
    if (!used[c]) sum.unmatched_channels.push_back(track.channels[c]);
  if (!track.rotations.empty() && head >= 0 && m.nodes[static_cast<std::size_t>(head)].matrix.empty()) {
    const auto& rest = m.nodes[static_cast<std::size_t>(head)].rotation;
    const std::array<double, 4> r = rest.size() == 4 ? std::array<double, 4>{rest[0], rest[1], rest[2], rest[3]} : std::array<double, 4>{0, 0, 0, 1};
    std::vector<float> q;
    for (const auto& p : track.rotations) {
      const auto v = qmul(r, {p[0], p[1], p[2], p[3]});
      for (double x : v) q.push_back(std::isfinite(x) ? static_cast<float>(x) : 0.0f);
      if (!std::isfinite(v[3])) q.back() = 1.0f;
    }
    animate(head, "rotation", add_floats(m, q, TINYGLTF_TYPE_VEC4, 4, false));
    sum.head_node = m.nodes[static_cast<std::size_t>(head)].name;
  }
  if (anim.channels.empty()) return invalid_argument((rig_path.empty() ? out_path : rig_path) + ": the character has no morph targets and no head node to animate");
  m.animations.push_back(anim);
  if (m.buffers.size() == 1) m.buffers[0].uri.clear();
  std::ostringstream os;
  if (!gltf.WriteGltfSceneToStream(&m, os, !binary, binary)) return io_error(out_path + ": cannot encode the glTF file");
  return EncodedAnimation{std::move(os).str(), std::move(sum)};
}

}  // namespace moodflow::output
