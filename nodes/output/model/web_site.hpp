// The pages moodflow serves (issue #18), as a web::Site: the viewer (`moodflow view`) and the live monitor
// (web_monitor). Each is a page from web/page/ with the shared avatar code, and the libraries it imports: three.js
// (core, GLTFLoader, OrbitControls) and @pixiv/three-vrm from web/node_modules, served from the project (nothing is
// fetched from outside at run time).
#pragma once

#include <string>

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

}  // namespace moodflow::web
