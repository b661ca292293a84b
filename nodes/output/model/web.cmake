# moodflow_web: the viewer's and live monitor's web server (Boost.Beast over Boost.Asio, header-only, from Debian's
# libboost-dev) and the pages' site (web/: the page files, and three.js and three-vrm from web/node_modules, which
# scripts/setup-tools.sh installs). Engine-free. Included from nodes/output/CMakeLists.txt and the app.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
find_package(Boost 1.74 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)
moodflow_model_library(moodflow_web ${CMAKE_CURRENT_LIST_DIR}/web_server.cpp ${CMAKE_CURRENT_LIST_DIR}/web_site.cpp)
target_link_libraries(moodflow_web PUBLIC moodflow_common PRIVATE Boost::headers fmt::fmt Threads::Threads)
# The pages, found at run time in MOODFLOW_WEB_DIR (the environment), else in the source tree's web/, else in
# share/moodflow/web beside the binary.
target_compile_definitions(moodflow_web PRIVATE MOODFLOW_WEB_SOURCE_DIR="${MOODFLOW_ROOT_DIR}/web")
