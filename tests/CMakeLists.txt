find_package(GTest REQUIRED)
include(GoogleTest)
set(MOODFLOW_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})  # for the test .cmake files shared with tests/standalone

# The node files every registration test checks (each must register a type).
get_property(node_files GLOBAL PROPERTY MOODFLOW_NODE_FILES)
set(node_files_inc "")
foreach(f IN LISTS node_files)
  file(RELATIVE_PATH rel ${PROJECT_SOURCE_DIR} ${f})
  string(APPEND node_files_inc "\"${rel}\",\n")
endforeach()
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/node_files.inc.tmp "${node_files_inc}")
configure_file(${CMAKE_CURRENT_BINARY_DIR}/node_files.inc.tmp ${CMAKE_CURRENT_BINARY_DIR}/node_files.inc COPYONLY)

add_executable(engine_tests
  engine/test_nodes.cpp
  engine/packet_test.cpp
  engine/histogram_test.cpp
  engine/clock_test.cpp
  engine/graph_validation_test.cpp
  engine/input_sync_test.cpp
  engine/runtime_test.cpp
  engine/registry_test.cpp
)
target_include_directories(engine_tests PRIVATE ${CMAKE_CURRENT_BINARY_DIR} ${PROJECT_SOURCE_DIR}/engine)
target_compile_definitions(engine_tests PRIVATE
  MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MOODFLOW_BINARY="$<TARGET_FILE:moodflow>")
target_link_libraries(engine_tests PRIVATE moodflow_nodes moodflow_engine GTest::gtest_main fmt::fmt)
gtest_discover_tests(engine_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS engine)

add_subdirectory(io)
add_subdirectory(tracking)
add_subdirectory(bilinear)
add_subdirectory(retarget)
add_subdirectory(headmotion)
add_subdirectory(retime)
add_subdirectory(output)
add_subdirectory(train)
add_subdirectory(batch)

# Every graph shipped in graphs/ validates with the real binary.
file(GLOB shipped_graphs ${PROJECT_SOURCE_DIR}/graphs/*.toml)
foreach(g IN LISTS shipped_graphs)
  get_filename_component(name ${g} NAME_WE)
  add_test(NAME graph_validates.${name} COMMAND moodflow validate ${g} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(graph_validates.${name} PROPERTIES LABELS graphs)
endforeach()

# The command line: exit codes and messages.
add_test(NAME cli_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/engine/cli_test.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(cli_test PROPERTIES LABELS engine)

# `moodflow train` end to end on real clips (skips without ../shared/data).
add_test(NAME train_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/train/train_test.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(train_test PROPERTIES LABELS product SKIP_RETURN_CODE 77)

# `moodflow enroll` in its scripted mode on the shipped takes, the puppet it starts over VMC, its refusals.
add_test(NAME enroll_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/train/enroll_test.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(enroll_test PROPERTIES LABELS product TIMEOUT 900)
# Its window and keys on a virtual display (Xvfb + xdotool), and the preview's window (skips without them).
add_test(NAME enroll_window_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/train/enroll_window_test.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(enroll_window_test PROPERTIES LABELS product SKIP_RETURN_CODE 77 TIMEOUT 600 RUN_SERIAL TRUE)

# The product end to end: train, replay every take to CSV/glTF/BVH/preview, the live graph over VMC (shipped takes
# always; CREMA-D and MEAD from ../shared/data, skipping without it).
foreach(set shipped crema mead)
  add_test(NAME product_test.${set} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/product/product_test.sh $<TARGET_FILE:moodflow> ${set}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(product_test.${set} PROPERTIES LABELS product SKIP_RETURN_CODE 77 TIMEOUT 900)
endforeach()

# Faults on the product path: signals at random points, unwritable sinks, truncated and corrupt inputs (always runs;
# reports skipped, 77, when the glTF validator or a read-only mount is not available here).
add_test(NAME fault_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/product/fault_test.sh $<TARGET_FILE:moodflow>
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(fault_test PROPERTIES LABELS product SKIP_RETURN_CODE 77 TIMEOUT 600)
