# Head-motion tests: the pitch tracker against Praat and synthetic tones.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SNDFILE_T REQUIRED IMPORTED_TARGET sndfile)
add_executable(headmotion_tests pitch_test.cpp headmotion_test.cpp bvh_test.cpp evaluation_test.cpp gesture_test.cpp keywords_test.cpp)
target_include_directories(headmotion_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(headmotion_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(headmotion_tests PRIVATE moodflow_nodes moodflow_engine moodflow_headmotion PkgConfig::SNDFILE_T GTest::gtest_main)
gtest_discover_tests(headmotion_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS headmotion)
