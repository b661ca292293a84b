// The display thread behind output::Window (see window.hpp): it alone calls highgui. It sleeps while no window is
// open; while one is, it creates and closes windows as asked, draws each window's newest image and pumps the events
// (waitKey, 10 ms), handing every key to every open window, and notices a window closed on the screen.
#include "output/window.hpp"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdint>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include <opencv2/highgui.hpp>

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdlib>
#include <cstddef>
#include <cstring>

namespace moodflow::output {

struct Window::State {
  std::string title;
  std::mutex mu;
  cv::Mat image;  // the newest image, not yet drawn
  bool fresh = false;
  bool created = false;  // by the display thread
  bool closed = false;   // closed on the screen (the display thread saw it gone): not drawn again
  std::deque<int> keys;
};

namespace {

constexpr int kPumpMs = 10;
constexpr std::size_t kMaxKeys = 64;

class Display {
 public:
  // Never destroyed: at the process's end the display thread is left waiting (every window's close has been done,
  // close() waits for it), so exit() neither joins it nor tears highgui down under it (it crashed there).
  static Display& get() {
    static Display* d = new Display;
    return *d;
  }

  void open(std::shared_ptr<Window::State> w) {
    {
      std::lock_guard lk(mu_);
      windows_.push_back(std::move(w));
    }
    cv_.notify_one();
  }

  // Returns once the display thread has destroyed the window (1 s at most): a window closed just before the process
  // exits must be gone before exit() destroys highgui's statics under the display thread (it crashed there).
  void close(const std::shared_ptr<Window::State>& w) {
    std::unique_lock lk(mu_);
    std::erase(windows_, w);
    closing_.push_back(w->title);
    const std::uint64_t ticket = ++closes_asked_;
    cv_.notify_one();
    closed_cv_.wait_for(lk, std::chrono::seconds(1), [&] { return closes_done_ >= ticket; });
  }

 private:
  Display() : thread_([this] { loop(); }) {}

  // A highgui call that fails (an OpenCV built without a GUI, a display gone) is said once; the window stays blank.
  template <class F>
  void guarded(F&& f) {
    try {
      f();
    } catch (const cv::Exception& e) {
      if (!failed_) spdlog::warn("window: {}", e.what());
      failed_ = true;
    }
  }

  void loop() {
    std::vector<std::shared_ptr<Window::State>> open;
    std::vector<std::string> closing;
    cv::Mat shown;
    std::unique_lock lk(mu_);
    for (;;) {
      cv_.wait(lk, [&] { return !windows_.empty() || !closing_.empty(); });
      open = windows_;
      closing.swap(closing_);
      const std::uint64_t closes = closes_asked_;
      lk.unlock();
      for (const std::string& t : closing) guarded([&] { cv::destroyWindow(t); });
      if (!closing.empty()) guarded([] { cv::waitKey(1); });  // the close takes effect in the events
      if (!closing.empty()) {
        std::lock_guard dl(mu_);
        closes_done_ = closes;
        closed_cv_.notify_all();
      }
      closing.clear();
      for (const auto& w : open) {
        bool draw = false;
        {
          std::lock_guard wl(w->mu);
          if (!w->created) {
            guarded([&] { cv::namedWindow(w->title, cv::WINDOW_AUTOSIZE | cv::WINDOW_GUI_NORMAL); });
            w->created = true;
          }
          if (w->fresh && !w->closed) {  // imshow would open a closed window again
            std::swap(shown, w->image);
            w->fresh = false;
            draw = true;
          }
        }
        if (draw) guarded([&] { cv::imshow(w->title, shown); });
      }
      int k = -1;
      if (!open.empty()) guarded([&] { k = cv::waitKey(kPumpMs); });
      if (failed_ && !open.empty()) std::this_thread::sleep_for(std::chrono::milliseconds(kPumpMs));
      if (k >= 0) {
        for (const auto& w : open) {
          std::lock_guard wl(w->mu);
          if (w->keys.size() < kMaxKeys) w->keys.push_back(k & 0xFF);
        }
      }
      // A window closed on the screen: highgui no longer shows it (its visible property below 1, or no such window).
      if (!failed_) {
        for (const auto& w : open) {
          if (!w->created || w->closed) continue;
          double visible = 1;
          try {
            visible = cv::getWindowProperty(w->title, cv::WND_PROP_VISIBLE);
          } catch (const cv::Exception&) {
            visible = -1;
          }
          if (visible < 1) {
            std::lock_guard wl(w->mu);
            w->closed = true;
          }
        }
      }
      open.clear();
      lk.lock();
    }
  }

  std::mutex mu_;
  std::condition_variable cv_;
  std::condition_variable closed_cv_;        // closes_done_ moved on
  std::uint64_t closes_asked_ = 0, closes_done_ = 0;
  std::vector<std::shared_ptr<Window::State>> windows_;
  std::vector<std::string> closing_;
  bool failed_ = false;  // the display thread's
  std::thread thread_;
};

}  // namespace

std::string display_problem() {
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if (wayland != nullptr && *wayland != 0) return "";
  const char* d = std::getenv("DISPLAY");
  if (d == nullptr || *d == 0) return "there is no display (DISPLAY is not set)";
  if (d[0] != ':') return "";  // a display over the network: Qt is left to reach it
  // A local display ":N" or ":N.S": its X server's socket must take a connection (the file, then Linux's abstract one).
  const std::string path = "/tmp/.X11-unix/X" + std::to_string(std::atoi(d + 1));
  for (const bool abstract : {false, true}) {
    sockaddr_un a{};
    a.sun_family = AF_UNIX;
    std::memcpy(a.sun_path + (abstract ? 1 : 0), path.c_str(), path.size());
    const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
    if (fd < 0) return "";
    const auto len = static_cast<socklen_t>(offsetof(sockaddr_un, sun_path) + (abstract ? 1 : 0) + path.size());
    const bool ok = connect(fd, reinterpret_cast<const sockaddr*>(&a), len) == 0;
    close(fd);
    if (ok) return "";
  }
  return fmt::format("no X server answers on DISPLAY={} ({})", d, path);
}

Window::Window(std::string title) : state_(std::make_shared<State>()) {
  state_->title = std::move(title);
  Display::get().open(state_);
}

Window::~Window() { Display::get().close(state_); }

void Window::show(const cv::Mat& image) {
  std::lock_guard lk(state_->mu);
  image.copyTo(state_->image);  // reuses the buffer the display thread handed back
  state_->fresh = true;
}

bool Window::closed() {
  std::lock_guard lk(state_->mu);
  return state_->closed;
}

int Window::key() {
  std::lock_guard lk(state_->mu);
  if (state_->keys.empty()) return -1;
  const int k = state_->keys.front();
  state_->keys.pop_front();
  return k;
}

}  // namespace moodflow::output
