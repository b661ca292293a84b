// Checksum and atomic file writing (see binary_file.hpp).
#include "common/binary_file.hpp"

#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace moodflow {

std::uint64_t fnv1a64(const char* data, std::size_t n) {
  std::uint64_t h = 14695981039346656037ull;
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

Status write_file_atomically(const std::string& path, std::string_view bytes, const std::string& prefix) {
  // A name of this process's own (host and pid): processes on several machines may write the same file of a shared
  // folder (moodflow batch's records and summary), and none may rename another's half-written copy.
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  const std::string tmp = path + ".tmp-" + host + "-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return io_error(prefix + "cannot open '" + tmp + "' for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) {
      out.close();
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);  // no half-written file left behind
      return io_error(prefix + "write failed (disk full?)");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    return io_error(prefix + "cannot rename '" + tmp + "': " + ec.message());
  }
  return Status::ok();
}

Status create_parent_folders(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (parent.empty() || std::filesystem::exists(parent, ec)) return Status::ok();
  std::filesystem::create_directories(parent, ec);
  if (ec) return io_error(path + ": cannot create its folder " + parent.string() + ": " + ec.message());
  return Status::ok();
}

}  // namespace moodflow
