// Build-time tool: writes dlib's frontal face detector (HOG + linear SVM, shipped inside dlib as a compressed string
// that takes get_frontal_face_detector() about a second to decompress) in dlib's serialisation, which reads back in
// milliseconds. The build runs it once; LandmarkDetector reads its output (tracking.cmake).
// Usage: make_face_detector OUT.dat
#include <dlib/image_processing/frontal_face_detector.h>

#include <cstdio>
#include <exception>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s OUT.dat\n", argv[0]);
    return 2;
  }
  try {
    dlib::serialize(argv[1]) << dlib::get_frontal_face_detector();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", argv[1], e.what());
    return 1;
  }
  return 0;
}
