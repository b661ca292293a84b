// Named-matrix container (see matrix_file.hpp).
#include "common/matrix_file.hpp"

#include "common/binary_file.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>

namespace moodflow {

static_assert(std::endian::native == std::endian::little, "the matrix file format is written as little-endian");

namespace {

constexpr char kMagic[8] = {'M', 'F', 'M', 'A', 'T', '\0', '\0', '\0'};
constexpr std::uint64_t kMaxCount = 1024, kMaxName = 256, kMaxElems = std::uint64_t{1} << 28;

std::string err(const std::string& path, const std::string& what) { return "model file '" + path + "': " + what; }

std::array<char, 8> tag(std::string_view kind) {
  std::array<char, 8> t{};
  std::memcpy(t.data(), kind.data(), std::min<std::size_t>(8, kind.size()));
  return t;
}

}  // namespace

const Eigen::MatrixXd* MatrixFile::find(std::string_view name) const {
  for (const auto& m : matrices) {
    if (m.name == name) return &m.value;
  }
  return nullptr;
}

Status save_matrices(const std::string& path, std::string_view kind, std::uint32_t version,
                     const std::vector<NamedMatrix>& matrices) {
  std::vector<char> bytes;
  append_bytes(bytes, kMagic, 8);
  const auto t = tag(kind);
  append_bytes(bytes, t.data(), 8);
  const std::uint32_t reserved = 0;
  append_bytes(bytes, &version, 4);
  append_bytes(bytes, &reserved, 4);
  const std::uint64_t count = matrices.size();
  append_bytes(bytes, &count, 8);
  for (const auto& m : matrices) {
    if (!m.value.allFinite()) return invalid_argument(err(path, "matrix '" + m.name + "' has non-finite values"));
    const std::uint64_t len = m.name.size(), rows = static_cast<std::uint64_t>(m.value.rows()),
                        cols = static_cast<std::uint64_t>(m.value.cols());
    append_bytes(bytes, &len, 8);
    append_bytes(bytes, m.name.data(), len);
    append_bytes(bytes, &rows, 8);
    append_bytes(bytes, &cols, 8);
    append_bytes(bytes, m.value.data(), 8 * rows * cols);
  }
  const std::uint64_t sum = fnv1a64(bytes.data(), bytes.size());
  append_bytes(bytes, &sum, 8);
  return write_file_atomically(path, std::string_view(bytes.data(), bytes.size()), "model file '" + path + "': ");
}

Result<MatrixFile> load_matrices(const std::string& path, std::string_view kind, std::uint32_t max_version) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return not_found(err(path, "cannot open for reading"));
  const std::streamoff size = in.tellg();
  if (size < 0) return io_error(err(path, "cannot determine its size"));
  std::vector<char> bytes(static_cast<std::size_t>(size));
  in.seekg(0);
  in.read(bytes.data(), size);
  if (!in) return io_error(err(path, "read failed"));
  if (bytes.size() < 40) return data_loss(err(path, "truncated: " + std::to_string(bytes.size()) + " bytes"));
  if (std::memcmp(bytes.data(), kMagic, 8) != 0) return invalid_argument(err(path, "not a moodflow model file (bad magic)"));
  const auto t = tag(kind);
  if (std::memcmp(bytes.data() + 8, t.data(), 8) != 0) {
    return invalid_argument(err(path, "holds another kind of model, not " + std::string(kind)));
  }
  std::uint64_t stored = 0;
  std::memcpy(&stored, bytes.data() + bytes.size() - 8, 8);
  if (fnv1a64(bytes.data(), bytes.size() - 8) != stored) return data_loss(err(path, "checksum mismatch: the file is corrupt or truncated"));
  MatrixFile f;
  std::memcpy(&f.version, bytes.data() + 16, 4);
  if (f.version < 1 || f.version > max_version) {
    return invalid_argument(err(path, "unsupported version " + std::to_string(f.version) + " (this build reads 1.." +
                                          std::to_string(max_version) + ")"));
  }
  std::size_t at = 24;
  const std::size_t end = bytes.size() - 8;
  auto u64 = [&](std::uint64_t& v) {
    if (at + 8 > end) return false;
    std::memcpy(&v, bytes.data() + at, 8);
    at += 8;
    return true;
  };
  std::uint64_t count = 0;
  if (!u64(count) || count > kMaxCount) return data_loss(err(path, "bad matrix count"));
  for (std::uint64_t i = 0; i < count; ++i) {
    std::uint64_t len = 0, rows = 0, cols = 0;
    if (!u64(len) || len > kMaxName || at + len > end) return data_loss(err(path, "bad matrix name"));
    NamedMatrix m;
    m.name.assign(bytes.data() + at, len);
    at += len;
    // (A 0 × huge matrix holds no data but would make every whole-matrix loop spin over its empty columns: an empty
    // matrix is 0 × 0 or has one dimension of at most kMaxName.)
    if (!u64(rows) || !u64(cols) || rows > kMaxElems || cols > kMaxElems || rows * cols > kMaxElems ||
        at + 8 * rows * cols > end || (rows * cols == 0 && std::max(rows, cols) > kMaxName)) {
      return data_loss(err(path, "matrix '" + m.name + "': sizes do not fit the file"));
    }
    m.value.resize(static_cast<Eigen::Index>(rows), static_cast<Eigen::Index>(cols));
    if (rows * cols > 0) std::memcpy(m.value.data(), bytes.data() + at, 8 * rows * cols);  // an empty matrix has no data()
    at += 8 * rows * cols;
    if (!m.value.allFinite()) return data_loss(err(path, "matrix '" + m.name + "' has NaN or infinite values"));
    f.matrices.push_back(std::move(m));
  }
  if (at != end) return data_loss(err(path, "trailing bytes after the last matrix"));
  return f;
}

}  // namespace moodflow
