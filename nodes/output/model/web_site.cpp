// The pages' sites: which files of web/ are served, at which URL.
#include "output/model/web_site.hpp"

#include <fmt/format.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <system_error>

namespace moodflow::web {

namespace fs = std::filesystem;

namespace {

bool has_pages(const fs::path& dir) {
  std::error_code ec;
  return fs::is_regular_file(dir / "page" / "avatar.js", ec);
}

}  // namespace

std::string web_dir() {
  if (const char* env = std::getenv("MOODFLOW_WEB_DIR"); env != nullptr && *env != '\0') return has_pages(env) ? env : "";
  if (has_pages(MOODFLOW_WEB_SOURCE_DIR)) return MOODFLOW_WEB_SOURCE_DIR;
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path installed = exe.parent_path().parent_path() / "share" / "moodflow" / "web";
    if (has_pages(installed)) return installed.string();
  }
  return "";
}

Result<Site> page_site(Page page) {
  const std::string dir = web_dir();
  if (dir.empty())
    return not_found(fmt::format("the viewer's pages are not found (looked in MOODFLOW_WEB_DIR, {} and share/moodflow/web beside the binary)", MOODFLOW_WEB_SOURCE_DIR));
  const fs::path root(dir);
  const std::string main = page == Page::kView ? "view" : "monitor";
  // URL -> file under web/.
  const std::pair<const char*, std::string> files[] = {
      {"/", "page/" + main + ".html"},
      {page == Page::kView ? "/view.js" : "/monitor.js", "page/" + main + ".js"},
      {"/avatar.js", "page/avatar.js"},
      {"/style.css", "page/style.css"},
      {"/lib/three.module.js", "node_modules/three/build/three.module.js"},
      {"/lib/three.core.js", "node_modules/three/build/three.core.js"},
      {"/lib/jsm/loaders/GLTFLoader.js", "node_modules/three/examples/jsm/loaders/GLTFLoader.js"},
      {"/lib/jsm/utils/BufferGeometryUtils.js", "node_modules/three/examples/jsm/utils/BufferGeometryUtils.js"},
      {"/lib/jsm/controls/OrbitControls.js", "node_modules/three/examples/jsm/controls/OrbitControls.js"},
      {"/lib/three-vrm.module.js", "node_modules/@pixiv/three-vrm/lib/three-vrm.module.js"},
  };
  Site site;
  site.websocket = page == Page::kMonitor;
  for (const auto& [url, file] : files) {
    const fs::path p = root / file;
    auto a = file_asset(p.string());
    if (!a) {
      if (file.rfind("node_modules/", 0) == 0)
        return not_found(fmt::format("{} is missing: scripts/setup-tools.sh installs the pages' libraries (npm)", p.string()));
      return a.status();
    }
    site.assets.emplace(url, std::move(*a));
  }
  return site;
}

Result<PrivateDir> PrivateDir::create() {
  std::string tmpl = (fs::temp_directory_path() / "moodflow-XXXXXX").string();
  if (::mkdtemp(tmpl.data()) == nullptr) return io_error(fmt::format("cannot make a private folder like {}", tmpl));
  return PrivateDir(tmpl);
}

PrivateDir::~PrivateDir() {
  if (path_.empty()) return;
  std::error_code ec;
  fs::remove_all(path_, ec);
}

bool valid_token(const std::string& t) {
  return t.size() >= 16 && std::all_of(t.begin(), t.end(), [](unsigned char c) { return std::isalnum(c) || c == '-' || c == '_'; });
}

std::string user_token() {
  fs::path dir;
  if (const char* x = std::getenv("XDG_STATE_HOME"); x != nullptr && *x == '/') {
    dir = fs::path(x) / "moodflow";
  } else if (const char* h = std::getenv("HOME"); h != nullptr && *h == '/') {
    dir = fs::path(h) / ".local" / "state" / "moodflow";
  } else {
    return "";
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  const fs::path file = dir / "monitor_token";
  {
    std::ifstream in(file);
    std::string t;
    if (in >> t && valid_token(t)) return t;
  }
  const std::string t = random_token();
  const int fd = ::open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) return "";
  const bool ok = ::write(fd, t.data(), t.size()) == static_cast<ssize_t>(t.size());
  ::close(fd);
  return ok ? t : "";
}

}  // namespace moodflow::web
