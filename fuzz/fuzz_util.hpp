// Shared by the fuzz targets: the input written to a file (the readers under test take paths, as users give them),
// in /dev/shm where there is one. Each target defines LLVMFuzzerTestOneInput; built with clang's -fsanitize=fuzzer
// (scripts/fuzz.sh) it is a libFuzzer binary, built with the normal compiler it links replay_main.cpp and replays
// its corpus and the kept findings (CTest fuzz_replay.*).
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace moodflow::fuzz {

inline std::string scratch_dir() {
  static const std::string dir = [] {
    const std::string base = std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path().string();
    std::string d = base + "/moodflow_fuzz_" + std::to_string(::getpid());
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline std::string write_input(const std::string& name, const std::uint8_t* data, std::size_t size) {
  const std::string path = scratch_dir() + "/" + name;
  if (std::FILE* f = std::fopen(path.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

}  // namespace moodflow::fuzz
