add_library(moodflow_engine STATIC
  clock.cpp
  diagnostics.cpp
  graph_loader.cpp
  dot.cpp
  harness.cpp
  registry.cpp
  runtime.cpp
  spec.cpp
  status.cpp
  trace.cpp
)
target_include_directories(moodflow_engine PUBLIC ${PROJECT_SOURCE_DIR}/include
                                           PRIVATE ${CONCURRENTQUEUE_INCLUDE_DIR})
target_link_libraries(moodflow_engine PUBLIC Threads::Threads
                                      PRIVATE tomlplusplus::tomlplusplus fmt::fmt spdlog::spdlog)
