# Retiming tests: the engine-free library against synthetic speech with a known warp (math.cmake).
include(${CMAKE_CURRENT_SOURCE_DIR}/math.cmake)

# On real speech and video (../shared/data; skipped where absent): the tracked mouth as truth; and the retime node
# through NodeHarness against exact answers (always runs).
add_executable(retime_tests retime_test.cpp retime_node_test.cpp)
target_include_directories(retime_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(retime_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(retime_tests PRIVATE moodflow_training moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(retime_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS retime)
