add_library(moodflow_engine STATIC
  chrome_trace.cpp
  clock.cpp
  context.cpp
  diagnostics.cpp
  dot.cpp
  graph_loader.cpp
  harness.cpp
  registry.cpp
  runtime.cpp
  scheduler.cpp
  sources.cpp
  spec.cpp
  stats.cpp
  status.cpp
  topology.cpp
)
target_include_directories(moodflow_engine PUBLIC ${PROJECT_SOURCE_DIR}/include
                                           PRIVATE ${CONCURRENTQUEUE_INCLUDE_DIR})
target_link_libraries(moodflow_engine PUBLIC Threads::Threads
                                      PRIVATE tomlplusplus::tomlplusplus fmt::fmt spdlog::spdlog)
