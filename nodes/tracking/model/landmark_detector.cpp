// LandmarkDetector (see landmark_detector.hpp). dlib's headers stay in this file.
#include "landmark_detector.hpp"

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/opencv/cv_image.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cerrno>
#include <cstdint>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include <pthread.h>
#include <sched.h>
#include <utility>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "tracking/model/procrustes.hpp"

namespace moodflow::face {

// The verify search: a region kVerifyRegion × the landmarks' box around the track, scaled to kVerifyWidth px
// wide (the face then spans about kVerifyWidth / kVerifyRegion px; HOG's window is 80 px).
constexpr float kVerifyRegion = 2.0f;

// The index of the highest-scoring detection (faces is not empty).
std::size_t strongest(const std::vector<std::pair<cv::Rect2f, double>>& faces) {
  std::size_t best = 0;
  for (std::size_t i = 1; i < faces.size(); ++i)
    if (faces[i].second > faces[best].second) best = i;
  return best;
}
constexpr double kVerifyWidth = 200.0;

struct LandmarkDetector::Impl {
  DetectorOptions opt;
  dlib::frontal_face_detector hog;
  cv::CascadeClassifier haar;
  dlib::shape_predictor predictor;
  cv::Mat small;
  bool tracking = false;
  LandmarkResult last;
  // The detector's box and the landmarks fitted in it, at the last detection. While tracking, the box for
  // the next frame is that box moved by the similarity taking the anchor's rigid points (brows, eyes, nose:
  // not the jaw or the mouth, which move with speech) onto the last frame's: a box framed like the boxes the
  // predictor was trained on, which does not breathe with the mouth (a box from the landmarks' bounding box
  // would grow with every open mouth and drift).
  cv::Rect2f anchor_box;
  Points2 anchor_rigid, last_rigid;
  static constexpr std::array<int, 31> kRigid = {17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32,
                                                 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47};
  static void rigid_points(const std::array<float, 136>& p, Points2& out) {
    out.resize(static_cast<Eigen::Index>(kRigid.size()), 2);
    for (std::size_t i = 0; i < kRigid.size(); ++i) {
      out(static_cast<Eigen::Index>(i), 0) = p[static_cast<std::size_t>(2 * kRigid[i])];
      out(static_cast<Eigen::Index>(i), 1) = p[static_cast<std::size_t>(2 * kRigid[i] + 1)];
    }
  }
  cv::Rect2f tracked_box() {
    rigid_points(last.points, last_rigid);
    const Similarity t = align_similarity(anchor_rigid, last_rigid);
    const Eigen::Vector2d c = t.apply(Eigen::Vector2d(anchor_box.x + 0.5 * anchor_box.width,
                                                     anchor_box.y + 0.5 * anchor_box.height));
    const float w = static_cast<float>(t.scale * anchor_box.width), h = static_cast<float>(t.scale * anchor_box.height);
    return {static_cast<float>(c.x()) - 0.5f * w, static_cast<float>(c.y()) - 0.5f * h, w, h};
  }
  int since_detect = 0, since_verify = 0;
  int levels_in_model = 0;

  // The background verify search (verify_in_background): one job at a time, on a copy of the frame.
  struct Verify {
    std::thread worker;
    std::mutex mu;
    std::condition_variable cv;
    bool pending = false, done = false, stop = false;
    bool discard = false;  // the running search's result is moot (a detection ran meanwhile): drop it when done
    bool go = true;        // false: held until release_search() (DetectorOptions::hold_search)
    cv::Mat gray, small;
    dlib::frontal_face_detector hog;
    cv::CascadeClassifier haar;
    cv::Rect roi;
    bool found = false;
    std::pair<cv::Rect2f, double> face;
    LandmarkResult fit;
  } bg;

  ~Impl() {
    if (bg.worker.joinable()) {
      {
        std::lock_guard<std::mutex> l(bg.mu);
        bg.stop = true;
      }
      bg.cv.notify_all();
      bg.worker.join();
    }
  }

  void worker_loop() {
    // When no frame waits for it, the search takes only the time the frames leave over: at the idle priority it never
    // takes a core from the tracker or the rest of a live graph (on 2 cores it did, and the frames it overlapped
    // took twice as long). Not nice 19, tried: a woken tracker preempts a SCHED_IDLE thread at once, a nice-19 one not
    // always, and one bench/latency.sh run with it gave a glass-to-VMC p99 of 7.1-14.3 ms (5.2-7.8 ms with this). Under
    // load the search can take seconds, so no frame or restart waits for it (reset() drops it); only the close joins.
    if (!opt.verify_waits) {
      sched_param sp{};
      pthread_setschedparam(pthread_self(), SCHED_IDLE, &sp);
    }
    std::unique_lock<std::mutex> l(bg.mu);
    for (;;) {
      bg.cv.wait(l, [&] { return bg.stop || (bg.pending && !bg.done && bg.go); });
      if (bg.stop) return;
      l.unlock();
      auto faces = detect(bg.gray, bg.roi, bg.small, bg.hog, bg.haar);
      bool found = !faces.empty();
      if (found) {
        bg.face = faces[strongest(faces)];
        bg.fit = LandmarkResult{};
        fit(bg.gray, bg.face.first, bg.fit);
      }
      l.lock();
      bg.found = found;
      bg.done = true;
      bg.cv.notify_all();
    }
  }

  void start_verify(const cv::Mat& gray, const cv::Rect& roi) {
    if (!bg.worker.joinable()) {
      if (opt.detector == Detector::kHaar) {
        bg.haar.load(opt.haar_path);
      } else {
        bg.hog = hog;
      }
      bg.worker = std::thread([this] { worker_loop(); });
    }
    {
      std::lock_guard<std::mutex> l(bg.mu);
      gray.copyTo(bg.gray);
      bg.roi = roi;
      bg.pending = true;
      bg.done = false;
      bg.go = !opt.hold_search;
    }
    bg.cv.notify_all();
  }
  void release_search() {
    {
      std::lock_guard<std::mutex> l(bg.mu);
      if (!bg.pending || bg.go) return;
      bg.go = true;
    }
    bg.cv.notify_all();
  }

  // Waits for a pending search; true when there was one, with `found` and the face in bg.
  bool finish_verify() {
    std::unique_lock<std::mutex> l(bg.mu);
    if (!bg.pending) return false;
    if (!bg.go) {
      bg.go = true;
      bg.cv.notify_all();
    }
    bg.cv.wait(l, [&] { return bg.done; });
    bg.pending = false;
    return !std::exchange(bg.discard, false);
  }
  // The same without waiting (verify_waits = false): true when a search has finished since; one still running stays
  // pending, for a later frame.
  bool poll_verify() {
    std::lock_guard<std::mutex> l(bg.mu);
    if (!bg.pending || !bg.done) return false;
    bg.pending = false;
    return !std::exchange(bg.discard, false);
  }
  bool verify_running() {
    std::lock_guard<std::mutex> l(bg.mu);
    return bg.pending && !bg.done;
  }
  // A detection makes the pending search moot: waits for it (verify_waits), or lets it finish and drops its result.
  void drop_verify() {
    if (opt.verify_waits) {
      finish_verify();
      return;
    }
    std::lock_guard<std::mutex> l(bg.mu);
    if (!bg.pending) return;
    if (bg.done || !bg.go) {  // finished, or held and not begun: nothing runs on
      bg.pending = false;
    } else {
      bg.discard = true;
    }
  }

  // Landmarks from a detector box, and the box's framing relative to them for tracking.
  void anchor(const cv::Mat& gray, const std::pair<cv::Rect2f, double>& face, LandmarkResult& r) {
    r = LandmarkResult{};
    fit(gray, face.first, r);
    r.found = true;
    r.detected = true;
    r.confidence = static_cast<float>(std::clamp((face.second + 1.0) / 2.0, 0.3, 1.0));
    anchor_box = face.first;
    rigid_points(r.points, anchor_rigid);
  }

  // The region the detector searches around a face box (kVerifyRegion × its size), inside the frame.
  static cv::Rect verify_region(const cv::Rect2f& b, const cv::Mat& gray) {
    const float mx = 0.5f * (kVerifyRegion - 1) * b.width, my = 0.5f * (kVerifyRegion - 1) * b.height;
    const cv::Rect roi(cv::Point(static_cast<int>(b.x - mx), static_cast<int>(b.y - my)),
                       cv::Size(static_cast<int>(kVerifyRegion * b.width), static_cast<int>(kVerifyRegion * b.height)));
    return roi & cv::Rect(0, 0, gray.cols, gray.rows);
  }

  static cv::Rect2f bbox(const std::array<float, 136>& p) {
    float x0 = p[0], x1 = p[0], y0 = p[1], y1 = p[1];
    for (int i = 0; i < 68; ++i) {
      x0 = std::min(x0, p[2 * i]);
      x1 = std::max(x1, p[2 * i]);
      y0 = std::min(y0, p[2 * i + 1]);
      y1 = std::max(y1, p[2 * i + 1]);
    }
    return {x0, y0, x1 - x0, y1 - y0};
  }

  void fit(const cv::Mat& gray, const cv::Rect2f& box, LandmarkResult& r) const {
    dlib::cv_image<unsigned char> img(cvIplImage(gray));
    const dlib::rectangle rect(static_cast<long>(box.x), static_cast<long>(box.y), static_cast<long>(box.x + box.width),
                               static_cast<long>(box.y + box.height));
    const dlib::full_object_detection s = predictor(img, rect);
    for (unsigned i = 0; i < 68 && i < s.num_parts(); ++i) {
      r.points[2 * i] = static_cast<float>(s.part(i).x());
      r.points[2 * i + 1] = static_cast<float>(s.part(i).y());
    }
    r.box = box;
  }

  // Detected faces (boxes in full-frame pixels) with scores; `roi` limits the search (empty: everywhere).
  std::vector<std::pair<cv::Rect2f, double>> detect(const cv::Mat& gray_full, cv::Rect roi = {}) { return detect(gray_full, roi, small, hog, haar); }
  // With the caller's buffer and detectors (the background search has its own copies: dlib's and OpenCV's
  // detectors keep scratch state).
  std::vector<std::pair<cv::Rect2f, double>> detect(const cv::Mat& gray_full, cv::Rect roi, cv::Mat& small, dlib::frontal_face_detector& hog,
                                                    cv::CascadeClassifier& haar) const {
    if (roi.area() == 0) roi = cv::Rect(0, 0, gray_full.cols, gray_full.rows);
    const cv::Mat gray = gray_full(roi);
    // In a region around a tracked face, scale so the face is ~100 px (HOG finds faces from ~80 px).
    const double s = roi.width == gray_full.cols ? opt.detect_scale : std::min(1.0, kVerifyWidth / std::max(1, roi.width));
    cv::resize(gray, small, cv::Size(), s, s, cv::INTER_AREA);
    std::vector<std::pair<cv::Rect2f, double>> out;
    const double min_h = opt.min_face_fraction * gray.rows;
    if (opt.detector == Detector::kHaar) {
      std::vector<cv::Rect> faces;
      std::vector<int> levels;
      std::vector<double> weights;
      haar.detectMultiScale(small, faces, levels, weights, 1.1, 3, 0, cv::Size(), cv::Size(), true);
      for (std::size_t i = 0; i < faces.size(); ++i) {
        cv::Rect2f b(faces[i].x / s + roi.x, faces[i].y / s + roi.y, faces[i].width / s, faces[i].height / s);
        if (b.height >= min_h) out.push_back({b, i < weights.size() ? weights[i] : 1.0});
      }
      return out;
    }
    dlib::cv_image<unsigned char> img(cvIplImage(small));
    std::vector<dlib::rect_detection> dets;
    hog(img, dets, 0.0);
    for (const auto& d : dets) {
      cv::Rect2f b(static_cast<float>(d.rect.left() / s + roi.x), static_cast<float>(d.rect.top() / s + roi.y),
                   static_cast<float>(d.rect.width() / s), static_cast<float>(d.rect.height() / s));
      if (b.height >= min_h) out.push_back({b, d.detection_confidence});
    }
    return out;
  }
};

namespace {

// dlib::shape_predictor has no constructor from its parts (only one that derives anchors and deltas anew), and its
// parts are private: dlib's deserialize is their only way in. These name them through the one door C++ leaves open
// to a private member's address, an explicit instantiation (where access is not checked, [temp.spec.general]).
using Shape = dlib::matrix<float, 0, 1>;
using Forests = std::vector<std::vector<dlib::impl::regression_tree>>;
using Anchors = std::vector<std::vector<unsigned long>>;
using Deltas = std::vector<std::vector<dlib::vector<float, 2>>>;
template <class Tag, typename Tag::type Member>
struct Expose {
  friend typename Tag::type member(Tag) { return Member; }
};
struct InitialShapeOf { using type = Shape dlib::shape_predictor::*; friend type member(InitialShapeOf); };
struct ForestsOf { using type = Forests dlib::shape_predictor::*; friend type member(ForestsOf); };
struct AnchorsOf { using type = Anchors dlib::shape_predictor::*; friend type member(AnchorsOf); };
struct DeltasOf { using type = Deltas dlib::shape_predictor::*; friend type member(DeltasOf); };
template struct Expose<InitialShapeOf, &dlib::shape_predictor::initial_shape>;
template struct Expose<ForestsOf, &dlib::shape_predictor::forests>;
template struct Expose<AnchorsOf, &dlib::shape_predictor::anchor_idx>;
template struct Expose<DeltasOf, &dlib::shape_predictor::deltas>;

// The predictor made of its parts, moved in.
dlib::shape_predictor make_predictor(Shape initial, Forests forests, Anchors anchors, Deltas deltas) {
  dlib::shape_predictor p;
  p.*member(InitialShapeOf{}) = std::move(initial);
  p.*member(ForestsOf{}) = std::move(forests);
  p.*member(AnchorsOf{}) = std::move(anchors);
  p.*member(DeltasOf{}) = std::move(deltas);
  return p;
}

// A dlib shape predictor file read from memory. dlib's own deserialize reads it a byte at a time through an istream
// (1.2 s for the 95 MB iBUG model, most of a tracker's start-up); this reads the same bytes in the same format
// (dlib/serialize.h: pack_int's control byte and little-endian bytes, float_details' mantissa and exponent;
// shape_predictor.h: version 1, initial shape, forests, anchors, deltas) straight from a buffer. tests/tracking
// checks that it gives the predictor dlib's reader gives, byte for byte.
class DlibBytes {
 public:
  DlibBytes(const unsigned char* p, const unsigned char* end) : p_(p), end_(end) {}

  // dlib's unpack_int for a signed type: control byte (0x80 the sign, 0x0F the byte count), then the bytes.
  long long sint() {
    const unsigned c = byte();
    const unsigned n = c & 0x0F;
    if (n == 0 || n > 8) throw std::runtime_error("bad integer");
    unsigned long long v = bytes(n);
    const auto x = static_cast<long long>(v);
    return (c & 0x80) ? -x : x;
  }
  // ... for an unsigned type: the reserved bits 0x70 masked, no sign.
  unsigned long long uint() {
    const unsigned n = byte() & 0x8F;
    if (n == 0 || n > 8) throw std::runtime_error("bad unsigned integer");
    return bytes(n);
  }
  // float_details: mantissa (int64), exponent (int16), converted as dlib converts them. The old ASCII format (a
  // control byte with any of 0x70 set) is refused: the caller then reads the file with dlib.
  float real() {
    if (p_ < end_ && (*p_ & 0x70) != 0) throw std::runtime_error("ASCII floats");
    const long long mantissa = sint();
    const long long exponent = sint();
    // dlib converts with ldexp((float)mantissa, exponent). Where the mantissa is exact in a float and 2^exponent is
    // a normal float, that is one multiply by 2^exponent: both are the exact product rounded once, so equal (and
    // several times faster than ldexpf). Else (inf, nan, extreme exponents) dlib's own conversion.
    if (exponent >= -126 && exponent <= 127 && mantissa > -(1LL << 24) && mantissa < (1LL << 24)) {
      return static_cast<float>(mantissa) * std::bit_cast<float>(static_cast<std::uint32_t>(exponent + 127) << 23);
    }
    return static_cast<float>(dlib::float_details(static_cast<dlib::int64>(mantissa), static_cast<dlib::int16>(exponent)));
  }
  std::size_t count() {
    const unsigned long long n = uint();
    if (n > static_cast<unsigned long long>(end_ - p_)) throw std::runtime_error("a count longer than the file");
    return static_cast<std::size_t>(n);
  }
  void column(dlib::matrix<float, 0, 1>& m) {
    long long nr = sint(), nc = sint();
    if (nr < 0 || nc < 0) nr = -nr, nc = -nc;  // the newer matrix format writes -nr, -nc
    if (nc != 1 || nr > end_ - p_) throw std::runtime_error("not a column vector");
    m.set_size(nr);
    for (long r = 0; r < nr; ++r) m(r) = real();
  }

 private:
  unsigned byte() {
    if (p_ >= end_) throw std::runtime_error("unexpected end of file");
    return *p_++;
  }
  unsigned long long bytes(unsigned n) {
    if (static_cast<std::size_t>(end_ - p_) < n) throw std::runtime_error("unexpected end of file");
    unsigned long long v = 0;
    for (unsigned i = n; i-- > 0;) v = (v << 8) | p_[i];
    p_ += n;
    return v;
  }

 public:
  const unsigned char* position() const { return p_; }

 private:
  const unsigned char* p_;
  const unsigned char* end_;
};

// The predictor of `path` into `out`, its first `levels` levels (0: all); false when the file is not in the binary
// format this reads (the caller then uses dlib's reader). Throws when the file cannot be read.
bool read_shape_predictor(const std::string& path, int levels, dlib::shape_predictor& out, int& levels_in_model) {
  // Mapped, not copied: the file's pages are the page cache's, shared by every process that loads the model.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(std::string("cannot open: ") + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || st.st_size <= 0) {
    ::close(fd);
    throw std::runtime_error("cannot read the file (empty?)");
  }
  const auto size = static_cast<std::size_t>(st.st_size);
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);
  if (map == MAP_FAILED) throw std::runtime_error(std::string("cannot map: ") + std::strerror(errno));
  ::madvise(map, size, MADV_SEQUENTIAL);
  struct Unmap {
    void* p;
    std::size_t n;
    ~Unmap() { ::munmap(p, n); }
  } unmap{map, size};
  const auto* bytes = static_cast<const unsigned char*>(map);
  DlibBytes in(bytes, bytes + size);
  try {
    if (in.sint() != 1) throw std::runtime_error("not version 1");
    dlib::matrix<float, 0, 1> initial;
    in.column(initial);
    std::vector<std::vector<dlib::impl::regression_tree>> forests(in.count());
    levels_in_model = static_cast<int>(forests.size());
    const std::size_t keep = levels > 0 ? std::min<std::size_t>(forests.size(), static_cast<std::size_t>(levels)) : forests.size();
    dlib::impl::regression_tree skipped;
    const std::uintptr_t page = static_cast<std::uintptr_t>(::sysconf(_SC_PAGESIZE));
    for (std::size_t l = 0; l < forests.size(); ++l) {
      // The pages read so far leave this process (they stay in the page cache): the peak is the model, not the
      // model and its file.
      const std::uintptr_t done = reinterpret_cast<std::uintptr_t>(in.position()) & ~(page - 1);
      if (done > reinterpret_cast<std::uintptr_t>(map)) ::madvise(map, done - reinterpret_cast<std::uintptr_t>(map), MADV_DONTNEED);
      const std::size_t trees = in.count();
      if (l < keep) forests[l].resize(trees);
      for (std::size_t t = 0; t < trees; ++t) {
        dlib::impl::regression_tree& tree = l < keep ? forests[l][t] : skipped;  // later levels: parsed past
        tree.splits.resize(in.count());
        for (auto& sp : tree.splits) {
          sp.idx1 = static_cast<unsigned long>(in.uint());
          sp.idx2 = static_cast<unsigned long>(in.uint());
          sp.thresh = in.real();
        }
        tree.leaf_values.resize(in.count());
        for (auto& leaf : tree.leaf_values) in.column(leaf);
      }
    }
    forests.resize(keep);
    std::vector<std::vector<unsigned long>> anchors(in.count());
    for (auto& a : anchors) {
      a.resize(in.count());
      for (auto& x : a) x = static_cast<unsigned long>(in.uint());
    }
    std::vector<std::vector<dlib::vector<float, 2>>> deltas(in.count());
    for (auto& d : deltas) {
      d.resize(in.count());
      for (auto& v : d) {
        v.x() = in.real();
        v.y() = in.real();
      }
    }
    if (anchors.size() != static_cast<std::size_t>(levels_in_model) || deltas.size() != anchors.size()) throw std::runtime_error("inconsistent levels");
    anchors.resize(keep), deltas.resize(keep);
    out = make_predictor(std::move(initial), std::move(forests), std::move(anchors), std::move(deltas));
    return true;
  } catch (const std::runtime_error&) {
    return false;  // not what this reader knows: dlib's reader decides
  }
}

// dlib's frontal face detector: from the file the build wrote (tracking.cmake), else decompressed by dlib (a second).
dlib::frontal_face_detector load_face_detector() {
#ifdef MOODFLOW_FACE_DETECTOR_DAT
  try {
    if (std::filesystem::is_regular_file(MOODFLOW_FACE_DETECTOR_DAT)) {
      dlib::frontal_face_detector d;
      dlib::deserialize(MOODFLOW_FACE_DETECTOR_DAT) >> d;
      if (d.num_detectors() > 0) return d;
    }
  } catch (const std::exception&) {
  }
#endif
  return dlib::get_frontal_face_detector();
}

}  // namespace

LandmarkDetector::LandmarkDetector(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LandmarkDetector::~LandmarkDetector() = default;

std::string LandmarkDetector::predictor_bytes() const {
  std::ostringstream out;
  dlib::serialize(impl_->predictor, out);
  return out.str();
}

std::string LandmarkDetector::face_detector_bytes() const {
  std::ostringstream out;
  dlib::serialize(impl_->hog, out);
  return out.str();
}

Result<std::unique_ptr<LandmarkDetector>> LandmarkDetector::create(const DetectorOptions& opt) {
  auto m = std::make_unique<Impl>();
  m->opt = opt;
  if (!std::filesystem::exists(opt.predictor_path)) {
    return not_found(fmt::format("{}: no such landmark model (Debian package libdlib-data installs it)", opt.predictor_path));
  }
  try {
    if (!read_shape_predictor(opt.predictor_path, opt.cascade_levels, m->predictor, m->levels_in_model)) {
      // Not the binary format read_shape_predictor knows (an old dlib's ASCII floats, say): dlib's own reader.
      if (opt.cascade_levels <= 0) {
        dlib::deserialize(opt.predictor_path) >> m->predictor;
      } else {
        // The first `cascade_levels` levels of the cascade only: read the model's parts as dlib writes them
        // (version, initial shape, forests, anchors, deltas), keep the leading levels, and read that back.
        std::ifstream in(opt.predictor_path, std::ios::binary);
        int version = 0;
        dlib::matrix<float, 0, 1> initial;
        std::vector<std::vector<dlib::impl::regression_tree>> forests;
        std::vector<std::vector<unsigned long>> anchors;
        std::vector<std::vector<dlib::vector<float, 2>>> deltas;
        dlib::deserialize(version, in);
        dlib::deserialize(initial, in);
        dlib::deserialize(forests, in);
        dlib::deserialize(anchors, in);
        dlib::deserialize(deltas, in);
        m->levels_in_model = static_cast<int>(forests.size());
        const std::size_t keep = std::min<std::size_t>(forests.size(), static_cast<std::size_t>(opt.cascade_levels));
        forests.resize(keep), anchors.resize(keep), deltas.resize(keep);
        m->predictor = make_predictor(std::move(initial), std::move(forests), std::move(anchors), std::move(deltas));
      }
    }
  } catch (const std::exception& e) {
    return data_loss(fmt::format("{}: not a dlib shape predictor: {}", opt.predictor_path, e.what()));
  }
  if (m->predictor.num_parts() != 68) {
    return invalid_argument(fmt::format("{}: has {} landmarks, the tracker needs the 68-point iBUG model",
                                        opt.predictor_path, m->predictor.num_parts()));
  }
  if (opt.detector == Detector::kHaar) {
    if (!m->haar.load(opt.haar_path)) {
      return not_found(fmt::format("{}: cannot load the Haar cascade (Debian package opencv-data installs it)", opt.haar_path));
    }
  } else {
    m->hog = load_face_detector();
  }
  return std::unique_ptr<LandmarkDetector>(new LandmarkDetector(std::move(m)));
}

void LandmarkDetector::reset() {
  // A search still running is moot: dropped, not waited for. One that no frame waits for runs at the idle priority,
  // and under load a tracker waiting on it at every loop of a file stalled for seconds (the run's stop with it).
  impl_->drop_verify();
  impl_->tracking = false;
  impl_->since_detect = 0;
}

void LandmarkDetector::release_search() { impl_->release_search(); }

LandmarkResult LandmarkDetector::process(const cv::Mat& gray) {
  Impl& m = *impl_;
  m.release_search();  // one the caller did not release
  LandmarkResult r;
  const cv::Rect2f frame(0, 0, static_cast<float>(gray.cols), static_cast<float>(gray.rows));
  bool need_detect = !m.tracking || (m.opt.redetect_every > 0 && ++m.since_detect >= m.opt.redetect_every);
  // A background search started on the last frame: its face re-anchors the track (the anchor's rigid points are
  // that frame's, so the similarity to the last frame's points carries the box forward); no face there: detect.
  if ((m.opt.verify_waits ? m.finish_verify() : m.poll_verify()) && m.tracking) {
    if (!m.bg.found) {
      need_detect = true;
    } else {
      m.anchor_box = m.bg.face.first;
      Impl::rigid_points(m.bg.fit.points, m.anchor_rigid);
      m.last.confidence = static_cast<float>(std::clamp((m.bg.face.second + 1.0) / 2.0, 0.3, 1.0));
    }
  }
  // Every few frames while tracking, the detector looks again in the region around the face: this
  // re-anchors a shape that drifted and notices a face that is gone (a shape predictor always returns a
  // shape, face or no face). In the background, the search starts once this frame is tracked (below).
  // Without waiting, a search still running when the next is due is let be; the next starts once it is done.
  bool verify_after = false;
  if (!need_detect && m.opt.verify_every > 0 && m.opt.verify_in_background && ++m.since_verify >= m.opt.verify_every &&
      (m.opt.verify_waits || !m.verify_running())) {
    m.since_verify = 0;
    verify_after = true;
  }
  if (!need_detect && m.opt.verify_every > 0 && !m.opt.verify_in_background && ++m.since_verify >= m.opt.verify_every) {
    m.since_verify = 0;
    const cv::Rect roi = m.verify_region(Impl::bbox(m.last.points), gray);
    auto faces = roi.area() > 0 ? m.detect(gray, roi) : decltype(m.detect(gray)){};
    if (faces.empty()) {
      need_detect = true;
    } else {
      m.anchor(gray, faces[strongest(faces)], r);
      m.tracking = true;
      m.last = r;
          return r;
    }
  }
  if (!need_detect) {
    // Track: the detector's box moved with the face (see tracked_box()).
    const cv::Rect2f lb = Impl::bbox(m.last.points);
    const cv::Rect2f box = m.tracked_box();
    if ((box & frame).area() < 0.5f * box.area()) {
      need_detect = true;  // mostly out of the frame: look again
    } else {
      m.fit(gray, box, r);
      const cv::Rect2f nb = Impl::bbox(r.points);
      const float iou = (nb & lb).area() / std::max(1.0f, (nb | lb).area());
      r.confidence = m.last.confidence * 0.9f + 0.1f * iou;
      // A face has texture; a blank or saturated region where the face was does not.
      cv::Scalar mean, sd;
      const cv::Rect roi = cv::Rect(nb) & cv::Rect(0, 0, gray.cols, gray.rows);
      if (roi.area() > 0) cv::meanStdDev(gray(roi), mean, sd);
      if (iou < 0.5f || r.confidence < m.opt.lost_below || roi.area() == 0 || sd[0] < m.opt.min_texture) {
        need_detect = true;  // the shape jumped or collapsed: the face is probably gone
      } else {
        r.found = true;
      }
    }
  }
  if (need_detect) {
    m.drop_verify();  // a search in flight is moot now
    m.since_detect = 0;
    auto faces = m.detect(gray);
    if (faces.empty()) {
      m.tracking = false;
      return LandmarkResult{};
    }
    // Several faces: the one nearest the last track (or the strongest when there was none).
    std::size_t best = 0;
    if (m.tracking || m.last.found) {
      const cv::Point2f c(m.last.box.x + m.last.box.width / 2, m.last.box.y + m.last.box.height / 2);
      float bd = 1e30f;
      for (std::size_t i = 0; i < faces.size(); ++i) {
        const cv::Point2f fc(faces[i].first.x + faces[i].first.width / 2, faces[i].first.y + faces[i].first.height / 2);
        const float d = std::hypot(fc.x - c.x, fc.y - c.y);
        if (d < bd) {
          bd = d;
          best = i;
        }
      }
    } else {
      best = strongest(faces);
    }
    // The whole-frame search runs coarse (detect_scale); a second look in the region around the face, at the
    // verify resolution, gives the box the predictor does best with (on CREMA-D, a coarse box gives 20-25%
    // error on the first frame, the refined one 4%).
    auto refined = m.detect(gray, m.verify_region(faces[best].first, gray));
    if (!refined.empty()) faces[best].first = refined[strongest(refined)].first;
    m.anchor(gray, faces[best], r);
    m.since_verify = 0;
  }
  m.tracking = r.found;
  m.last = r;
  // The background search on this frame, around the face just tracked, in the time before the next frame: not beside
  // this frame's fit, which on a 2-core machine whose cores share their caches took twice as long with it (every
  // fifth frame was the tracker's p99).
  if (verify_after && r.found && !r.detected) {
    const cv::Rect roi = m.verify_region(Impl::bbox(r.points), gray);
    if (roi.area() > 0) m.start_verify(gray, roi);
  }
  return r;
}

}  // namespace moodflow::face
