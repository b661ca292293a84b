# moodflow: a real-time streaming dataflow engine for expressive facial animation.
#
# Options (all OFF/ON as shown by default):
#   MOODFLOW_BUILD_TESTS   ON   GoogleTest suites under tests/, registered with CTest
#   MOODFLOW_BUILD_BENCH   ON   benchmarks under bench/ (peers are optional: built when found)
#   MOODFLOW_SANITIZE      ""   "address,undefined" or "thread": instrument everything (see CMakePresets.json)
#   MOODFLOW_WERROR        OFF  warnings are errors
#   MOODFLOW_FUZZ          OFF  libFuzzer targets under fuzz/ (clang; the `fuzz` preset); otherwise the same targets
#                               are built as corpus replayers and run by CTest (fuzz_replay.*)
# Presets: release, debug, asan (ASan+UBSan), tsan, fuzz. `cmake --preset release && cmake --build --preset release`.
cmake_minimum_required(VERSION 3.25)
project(moodflow VERSION 0.1.0 LANGUAGES CXX)

option(MOODFLOW_BUILD_TESTS "Build the test suites" ON)
option(MOODFLOW_BUILD_BENCH "Build the benchmarks" ON)
option(MOODFLOW_WERROR "Treat warnings as errors" OFF)
option(MOODFLOW_FUZZ "Build the fuzz targets as libFuzzer binaries (clang)" OFF)
set(MOODFLOW_SANITIZE "" CACHE STRING "Sanitizers to build with: address,undefined | thread | empty")

set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/compile_settings.cmake)
if(MOODFLOW_WERROR)
  add_compile_options(-Werror)
endif()
if(MOODFLOW_SANITIZE)
  add_compile_options(-fsanitize=${MOODFLOW_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${MOODFLOW_SANITIZE})
endif()
if(MOODFLOW_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json REQUIRED)
find_path(CONCURRENTQUEUE_INCLUDE_DIR concurrentqueue/blockingconcurrentqueue.h REQUIRED)

# The engine: knows nothing about faces or audio.
add_subdirectory(engine)
# Node capabilities: each folder adds its sources to the OBJECT library moodflow_nodes, so no node's
# registration can be dropped by the linker.
add_library(moodflow_nodes OBJECT)
target_link_libraries(moodflow_nodes PUBLIC moodflow_engine)
set_property(GLOBAL PROPERTY MOODFLOW_NODE_FILES "")
function(moodflow_add_nodes)
  foreach(src IN LISTS ARGN)
    target_sources(moodflow_nodes PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/${src})
    set_property(GLOBAL APPEND PROPERTY MOODFLOW_NODE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/${src})
  endforeach()
endfunction()
add_subdirectory(nodes)
add_subdirectory(apps)

if(MOODFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MOODFLOW_BUILD_TESTS OR MOODFLOW_FUZZ)
  add_subdirectory(fuzz)
endif()
if(MOODFLOW_BUILD_BENCH)
  add_subdirectory(bench)
endif()
