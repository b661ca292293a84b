# Output node tests: vmc_sender against a liblo OSC server, csv_writer; the viewer's and monitor's web server; the file exports read back by independent
# readers; the glTF files checked by the Khronos validator (npm, tools/gltf-validator; skips where not installed).
find_package(TinyGLTF REQUIRED)
find_package(Boost 1.74 REQUIRED)
add_executable(output_tests output_test.cpp export_test.cpp web_server_test.cpp)
target_include_directories(output_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(output_tests PRIVATE moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt TinyGLTF::TinyGLTF Boost::headers)
gtest_discover_tests(output_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS output)

add_test(NAME gltf_validator_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/gltf_validate.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(gltf_validator_test PROPERTIES LABELS output SKIP_RETURN_CODE 77)
