// A small validated binary container for named double matrices (model files in the performer bundle):
// magic + kind tag, version, then per matrix its name, rows and columns, the values (column-major, little-
// endian), and an FNV-1a 64 checksum of everything before it. save() writes a temporary file and renames it;
// load() checks sizes against the file length before allocating, the checksum, and finite values, and every
// error names the file.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <moodflow/status.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace moodflow {

struct NamedMatrix {
  std::string name;
  Eigen::MatrixXd value;
};

// `kind` (≤ 8 characters) tells file types apart ("BILINEAR", ...); `version` is the caller's format version.
Status save_matrices(const std::string& path, std::string_view kind, std::uint32_t version,
                     const std::vector<NamedMatrix>& matrices);

struct MatrixFile {
  std::uint32_t version = 0;
  std::vector<NamedMatrix> matrices;
  // The matrix called `name`, or nullptr.
  const Eigen::MatrixXd* find(std::string_view name) const;
};

// Reads a file of this `kind` with a version in [1, max_version].
Result<MatrixFile> load_matrices(const std::string& path, std::string_view kind, std::uint32_t max_version);

}  // namespace moodflow
