# bilinear_math_tests: the engine-free expression model (moodflow_bilinear) against synthetic truth. Included from
# tests/bilinear/CMakeLists.txt and tests/standalone (the library built alone). MOODFLOW_TESTS_DIR: tests/.
add_executable(bilinear_math_tests ${MOODFLOW_TESTS_DIR}/bilinear/bilinear_math_test.cpp ${MOODFLOW_TESTS_DIR}/tracking/alloc_counter.cpp)
target_include_directories(bilinear_math_tests PRIVATE ${MOODFLOW_TESTS_DIR})
target_link_libraries(bilinear_math_tests PRIVATE moodflow_bilinear GTest::gtest_main)
gtest_discover_tests(bilinear_math_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS bilinear)
