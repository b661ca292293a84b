# face_math_tests: unit tests of the engine-free tracking math (moodflow_face). Included from tests/CMakeLists.txt
# (or tests/tracking/CMakeLists.txt, or tests/standalone) after GoogleTest is found and the library exists.
# MOODFLOW_TESTS_DIR: tests/.
add_executable(face_math_tests
  ${MOODFLOW_TESTS_DIR}/tracking/gaze_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/head_pose_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/one_euro_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/pca_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/procrustes_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/shape_model_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/warp_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/performer_test.cpp
  ${MOODFLOW_TESTS_DIR}/tracking/alloc_counter.cpp
)
target_include_directories(face_math_tests PRIVATE ${MOODFLOW_TESTS_DIR})
target_compile_definitions(face_math_tests PRIVATE MOODFLOW_SOURCE_DIR="${MOODFLOW_TESTS_DIR}/..")
target_link_libraries(face_math_tests PRIVATE moodflow_face GTest::gtest_main)
gtest_discover_tests(face_math_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS tracking)
