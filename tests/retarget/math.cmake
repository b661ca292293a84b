# retarget_math_tests: the engine-free retargeting library (moodflow_retarget): NNLS against brute force, keyshapes,
# rigs, the geometric channels. Included from tests/retarget/CMakeLists.txt and tests/standalone. MOODFLOW_TESTS_DIR: tests/.
add_executable(retarget_math_tests ${MOODFLOW_TESTS_DIR}/retarget/retarget_math_test.cpp
               ${MOODFLOW_TESTS_DIR}/retarget/face_geometry_test.cpp ${MOODFLOW_TESTS_DIR}/tracking/alloc_counter.cpp)
target_include_directories(retarget_math_tests PRIVATE ${MOODFLOW_TESTS_DIR})
target_compile_definitions(retarget_math_tests PRIVATE MOODFLOW_SOURCE_DIR="${MOODFLOW_TESTS_DIR}/..")
target_link_libraries(retarget_math_tests PRIVATE moodflow_retarget GTest::gtest_main)
gtest_discover_tests(retarget_math_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS retarget)
