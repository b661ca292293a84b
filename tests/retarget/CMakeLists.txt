# Retargeting tests: the engine-free library (NNLS vs brute force, keyshapes, rigs) and real-data checks.
include(${CMAKE_CURRENT_SOURCE_DIR}/math.cmake)

add_executable(retarget_tests retarget_test.cpp face_channels_test.cpp)
target_include_directories(retarget_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(retarget_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}" MOODFLOW_BINARY="$<TARGET_FILE:moodflow>")
target_link_libraries(retarget_tests PRIVATE moodflow_training moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(retarget_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS retarget)
