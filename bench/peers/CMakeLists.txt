# Peer programs moodflow's benchmark is compared against; each is built only when its framework
# is installed (bench/install-peers.sh installs both):
#   bench_peer_tbb   oneTBB flow graph       (find_package(TBB))
#   bench_peer_gst   GStreamer 1.x + appsrc  (pkg-config: gstreamer-1.0, gstreamer-app-1.0)
# Works as add_subdirectory(peers) from bench/ and standalone:
#   cmake -S bench/peers -B /tmp/peers-build -DCMAKE_BUILD_TYPE=Release && cmake --build /tmp/peers-build
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.25)
  project(moodflow_bench_peers LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  set(CMAKE_CXX_EXTENSIONS OFF)
  if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
    set(CMAKE_BUILD_TYPE Release)
  endif()
  add_compile_options(-Wall -Wextra -Wpedantic)
endif()

find_package(Threads REQUIRED)

find_package(TBB CONFIG QUIET)
if(TBB_FOUND)
  add_executable(bench_peer_tbb tbb_peer.cpp)
  target_compile_features(bench_peer_tbb PRIVATE cxx_std_20)
  target_link_libraries(bench_peer_tbb PRIVATE TBB::tbb Threads::Threads)
else()
  message(STATUS "bench peers: oneTBB not found, skipping bench_peer_tbb (bench/install-peers.sh installs it)")
endif()

find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(GST QUIET IMPORTED_TARGET gstreamer-1.0 gstreamer-app-1.0)
endif()
if(GST_FOUND)
  add_executable(bench_peer_gst gst_peer.cpp)
  target_compile_features(bench_peer_gst PRIVATE cxx_std_20)
  target_link_libraries(bench_peer_gst PRIVATE PkgConfig::GST Threads::Threads)
else()
  message(STATUS "bench peers: GStreamer (gstreamer-1.0, gstreamer-app-1.0) not found, skipping bench_peer_gst "
                 "(bench/install-peers.sh installs it)")
endif()
