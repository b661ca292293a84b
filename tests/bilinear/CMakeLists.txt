# Expression model tests: the engine-free library (synthetic truth) and, on real clips, recognition and the shader.
include(${CMAKE_CURRENT_SOURCE_DIR}/math.cmake)

add_executable(expression_tests expression_test.cpp)
target_include_directories(expression_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(expression_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(expression_tests PRIVATE moodflow_training moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(expression_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS bilinear)
