# face_math_tests: unit tests of the engine-free tracking math (moodflow_face). Included from tests/CMakeLists.txt
# (or tests/tracking/CMakeLists.txt) after GoogleTest is found and nodes/tracking/face/face.cmake is included.
add_executable(face_math_tests
  ${CMAKE_CURRENT_LIST_DIR}/face_math_test.cpp
  ${CMAKE_CURRENT_LIST_DIR}/performer_test.cpp
  ${CMAKE_CURRENT_LIST_DIR}/alloc_counter.cpp
)
target_include_directories(face_math_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(face_math_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(face_math_tests PRIVATE moodflow_face GTest::gtest_main)
gtest_discover_tests(face_math_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS tracking)
