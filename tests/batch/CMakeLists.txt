# `moodflow batch`: its parts on their own (always run), the command end to end on the shipped takes (always run),
# and on a one-node Slurm cluster the test starts itself (skipped where the daemons cannot start).
add_executable(batch_unit_tests batch_unit_test.cpp)
target_link_libraries(batch_unit_tests PRIVATE moodflow_batch GTest::gtest_main)
gtest_discover_tests(batch_unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS batch)

add_test(NAME batch_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/batch_test.sh $<TARGET_FILE:moodflow> WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(batch_test PROPERTIES LABELS "batch;product" SKIP_RETURN_CODE 77 TIMEOUT 600)

add_test(NAME slurm_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm_test.sh $<TARGET_FILE:moodflow> WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm_test PROPERTIES LABELS "batch;product" SKIP_RETURN_CODE 77 TIMEOUT 900)
