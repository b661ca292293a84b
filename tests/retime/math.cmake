# retime_math_tests: the engine-free retiming library (moodflow_retime) against synthetic speech with a known time
# warp. Included from tests/retime/CMakeLists.txt and tests/standalone (the library built alone). MOODFLOW_TESTS_DIR: tests/.
add_executable(retime_math_tests ${MOODFLOW_TESTS_DIR}/retime/retime_math_test.cpp)
target_include_directories(retime_math_tests PRIVATE ${MOODFLOW_TESTS_DIR})
target_link_libraries(retime_math_tests PRIVATE moodflow_retime moodflow_common GTest::gtest_main)
gtest_discover_tests(retime_math_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS retime)
