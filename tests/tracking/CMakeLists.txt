# Tracking tests: the dlib tracker against independent reference landmarks, the landmark CSV readers;
# the engine-free face math library's tests come from face.cmake.
add_executable(tracking_tests tracking_test.cpp)
target_include_directories(tracking_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_compile_definitions(tracking_tests PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(tracking_tests PRIVATE moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(tracking_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS tracking)

include(${CMAKE_CURRENT_SOURCE_DIR}/face.cmake)

# The landmark model as the detector loads it, against dlib's own reader (the reference).
find_package(dlib REQUIRED)
add_executable(landmark_model_tests landmark_model_test.cpp)
target_include_directories(landmark_model_tests PRIVATE ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(landmark_model_tests PRIVATE moodflow_landmarks dlib::dlib GTest::gtest_main)
gtest_discover_tests(landmark_model_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS tracking)

# Pupils, blinks and jaw against MediaPipe Face Mesh's results for the shared clips, in both modes (skips without
# ../shared/data).
add_test(NAME mediapipe_compare COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mediapipe_compare.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(mediapipe_compare PROPERTIES LABELS tracking SKIP_RETURN_CODE 77 TIMEOUT 900)
