# Retargeting tests: the engine-free library (NNLS vs brute force, keyshapes, rigs) and real-data checks.
add_executable(retarget_math_tests retarget_math_test.cpp ${PROJECT_SOURCE_DIR}/tests/tracking/alloc_counter.cpp)
target_include_directories(retarget_math_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(retarget_math_tests PRIVATE moodflow_retarget GTest::gtest_main)
gtest_discover_tests(retarget_math_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS retarget)

add_executable(retarget_tests retarget_test.cpp)
target_include_directories(retarget_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(retarget_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}" MOODFLOW_BINARY="$<TARGET_FILE:moodflow>")
target_link_libraries(retarget_tests PRIVATE moodflow_training moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(retarget_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS retarget)
