// The binary model files of a bundle: the named-matrix container (bilinear.mat, keyshapes.mat, headmotion.mat) and
// the PCA files (face_shape.pca, face_texture.pca), from any bytes. The first byte picks the reader; an odd second
// byte makes the target fix the trailing checksum so the fuzzer gets past it into the parser. Sizes are validated
// before allocation: a header claiming a huge matrix is an error, not an allocation (libFuzzer's -malloc_limit_mb
// reports one).
#include <cstdint>
#include <cstring>
#include <vector>

#include "common/binary_file.hpp"
#include "common/matrix_file.hpp"
#include "fuzz_util.hpp"
#include "tracking/model/pca.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  const int reader = data[0] % 4;
  std::vector<char> bytes(reinterpret_cast<const char*>(data) + 2, reinterpret_cast<const char*>(data) + size);
  if ((data[1] & 1) != 0 && bytes.size() >= 8) {
    const std::uint64_t sum = moodflow::fnv1a64(bytes.data(), bytes.size() - 8);
    std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);
  }
  const std::string path = moodflow::fuzz::write_input("model.bin", reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
  static const char* kKinds[] = {"BILINEAR", "KEYSHAPE", "HEADMOTN"};
  if (reader < 3) {
    auto m = moodflow::load_matrices(path, kKinds[reader], 1);
    if (m)
      for (const auto& x : m->matrices) (void)x.value.sum();
  } else {
    auto p = moodflow::face::Pca::load(path);
    (void)p;
  }
  return 0;
}
