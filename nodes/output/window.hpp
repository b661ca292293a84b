// A window on the screen for a node or a command (the preview, moodflow enroll). OpenCV's highgui, with its Qt or GTK
// back end, must be driven from one thread, and that thread must pump the window's events. A node runs on whichever
// worker takes it, and the main thread waits in run_graph, so neither can: every highgui call in the process is made
// by one display thread, started with the first window and kept to the process's end. show() hands it a copy of the
// image (it shows the newest); key() takes the keys pressed since; closed() says the window was closed on the
// screen. Thread-safe.
#pragma once

#include <memory>
#include <string>

#include <opencv2/core/mat.hpp>

namespace moodflow::output {

// Why no window can open in this process: no DISPLAY or WAYLAND_DISPLAY, or no X server answering on a local DISPLAY
// (":N"); "" when one can. Qt aborts the whole process when it cannot connect, so a window's owner asks first.
std::string display_problem();

class Window {
 public:
  // Opens a window titled `title` (its image appears with the first show()).
  explicit Window(std::string title);
  ~Window();  // closes it
  Window(const Window&) = delete;
  Window& operator=(const Window&) = delete;

  // Shows `image` (8-bit BGR or gray): copied, then drawn by the display thread within about 10 ms.
  void show(const cv::Mat& image);
  // The oldest key pressed while this window was open and not yet taken (highgui's code: 27 Esc, 13 Enter, ' '), or
  // -1. At most 64 are kept.
  int key();
  // The window was closed on the screen (its close button: the window manager's WM_DELETE_WINDOW). It is not drawn
  // again; the owner decides what that means (the preview ends the run, enroll stops, as with Esc).
  bool closed();

  struct State;

 private:
  std::shared_ptr<State> state_;
};

}  // namespace moodflow::output
