# The training command's helpers: SVG plots and progress bars (apps/moodflow/, the moodflow_app_util library).
# (The end-to-end `moodflow train` test, train_test.sh, is registered in tests/CMakeLists.txt.)
add_executable(app_util_tests app_util_test.cpp)
target_link_libraries(app_util_tests PRIVATE moodflow_app_util GTest::gtest_main)
gtest_discover_tests(app_util_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS product)
