# Output node tests: vmc_sender against a liblo OSC server, csv_writer.
add_executable(output_tests output_test.cpp)
target_include_directories(output_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(output_tests PRIVATE moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(output_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS output)
