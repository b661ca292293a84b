// The pages moodflow serves (issue #18), as a web::Site: the viewer (`moodflow view`) and the live monitor
// (web_monitor). Each is a page from web/page/ with the shared avatar code, and the libraries it imports: three.js
// (core, GLTFLoader, OrbitControls) and @pixiv/three-vrm from web/node_modules, served from the project (nothing is
// fetched from outside at run time).
#pragma once

#include <string>
#include <utility>

#include "moodflow/status.hpp"
#include "output/model/web_server.hpp"

namespace moodflow::web {

enum class Page { kView, kMonitor };

// The folder the pages are read from (MOODFLOW_WEB_DIR, else the source tree's web/, else share/moodflow/web beside
// the binary); empty when none has them.
std::string web_dir();

// The page, its scripts and the libraries, at "/" and the paths the page imports. Errors say what is missing (the
// npm libraries: run scripts/setup-tools.sh).
Result<Site> page_site(Page page);

// A folder only this process may use (mkdtemp, mode 0700, in the temporary directory), removed with what it holds
// when destroyed: where the servers' generated assets (the monitor's character, the viewer's WAV) are written
// before they are read into memory, so no other user can plant a file or link in their place.
class PrivateDir {
 public:
  static Result<PrivateDir> create();
  PrivateDir(PrivateDir&& o) noexcept : path_(std::exchange(o.path_, {})) {}
  PrivateDir(const PrivateDir&) = delete;
  PrivateDir& operator=(const PrivateDir&) = delete;
  ~PrivateDir();
  std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  explicit PrivateDir(std::string p) : path_(std::move(p)) {}
  std::string path_;
};

// The token of this user's monitor URLs: kept in $XDG_STATE_HOME/moodflow/monitor_token (or
// ~/.local/state/moodflow/monitor_token), mode 0600, made with random_token() the first time, so that a page left
// open keeps working when the graph starts again. Empty when it cannot be kept there (then each run draws its own).
std::string user_token();
// A token given by hand must be 16 or more letters, digits, '-' or '_' (it goes into a URL and a cookie as it is).
bool valid_token(const std::string& t);

}  // namespace moodflow::web
