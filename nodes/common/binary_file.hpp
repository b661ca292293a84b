// Helpers the model files and the file sinks share: an FNV-1a 64 checksum, appending raw bytes, writing a file under a
// temporary name then renaming it (so a crash never leaves a half-written file under the real name), and making the
// folders an output file goes in.
#pragma once

#include <cstdint>
#include <moodflow/status.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace moodflow {

std::uint64_t fnv1a64(const char* data, std::size_t n);

inline void append_bytes(std::vector<char>& out, const void* p, std::size_t n) {
  const char* c = static_cast<const char*>(p);
  out.insert(out.end(), c, c + n);
}

// Writes `bytes` to PATH.tmp-HOST-PID and renames it to PATH (a reader sees the old file or the new one). Errors: io_error, the message prefixed by `prefix`.
Status write_file_atomically(const std::string& path, std::string_view bytes, const std::string& prefix);

// The folders above `path` made where they are missing, as the file sinks do at open (`--arg out=DIR` need not
// exist). Error: io_error "PATH: cannot create its folder FOLDER: why".
Status create_parent_folders(const std::string& path);

}  // namespace moodflow
