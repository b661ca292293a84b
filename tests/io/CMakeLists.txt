# Media I/O tests: every *_test.cpp in this folder (device families add theirs without editing this file).
file(GLOB io_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(io_tests ${io_test_sources})
target_include_directories(io_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes/io ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(io_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                            MOODFLOW_BINARY="$<TARGET_FILE:moodflow>")
target_link_libraries(io_tests PRIVATE moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(io_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS io)
