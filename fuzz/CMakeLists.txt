# Fuzz targets (issue #8): the graph loader + validator, the bundle's model files and text files (manifest,
# keymorphs), the landmark and head-pose readers, the VMC/OSC encoder, the web server's request handling (#18).
# With MOODFLOW_FUZZ (the `fuzz` preset, clang) each is a libFuzzer binary (scripts/fuzz.sh runs them); otherwise
# each links replay_main.cpp and CTest replays its seed corpus (fuzz/corpus/NAME, plus the graph target's seeds in graphs/ and tests/engine/bad_graphs/) and the kept
# findings (fuzz/regressions/NAME) under the normal build.
set(moodflow_fuzz_targets graph model_file bundle track_file vmc web_request)
# Seeds that live elsewhere in the tree (read in place, not copied): every shipped graph and the bad-graph corpus.
set(moodflow_fuzz_seeds_graph ${PROJECT_SOURCE_DIR}/graphs ${PROJECT_SOURCE_DIR}/tests/engine/bad_graphs)
foreach(t IN LISTS moodflow_fuzz_targets)
  if(MOODFLOW_FUZZ)
    add_executable(${t}_fuzzer ${t}_fuzzer.cpp)
    target_link_options(${t}_fuzzer PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${t}_fuzzer ${t}_fuzzer.cpp replay_main.cpp)
    add_test(NAME fuzz_replay.${t} COMMAND ${t}_fuzzer ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${t}
                                            ${moodflow_fuzz_seeds_${t}})
    set_tests_properties(fuzz_replay.${t} PROPERTIES LABELS fuzz)
  endif()
  target_include_directories(${t}_fuzzer PRIVATE ${PROJECT_SOURCE_DIR}/nodes ${CMAKE_CURRENT_SOURCE_DIR})
  if(t STREQUAL web_request)
    target_link_libraries(${t}_fuzzer PRIVATE moodflow_web)  # the server's library alone: no engine, no nodes
  else()
    target_link_libraries(${t}_fuzzer PRIVATE moodflow_nodes moodflow_engine)
  endif()
endforeach()
