# Engine benchmark (moodflow's side), Google Benchmark micro-benchmarks, and the peers (oneTBB flow::graph,
# GStreamer) when bench/install-peers.sh has installed them. bench/run_engine_bench.sh runs them all.
find_package(benchmark REQUIRED)
add_executable(bench_engine engine_bench.cpp)
target_link_libraries(bench_engine PRIVATE moodflow_nodes moodflow_engine fmt::fmt)

add_executable(bench_face_model face_model_bench.cpp)
target_include_directories(bench_face_model PRIVATE ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(bench_face_model PRIVATE moodflow_training moodflow_nodes moodflow_engine fmt::fmt)

add_executable(bench_expression expression_bench.cpp)
target_include_directories(bench_expression PRIVATE ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(bench_expression PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_expression PRIVATE moodflow_training moodflow_nodes moodflow_engine fmt::fmt)

add_executable(bench_retarget retarget_bench.cpp)
target_include_directories(bench_retarget PRIVATE ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(bench_retarget PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_retarget PRIVATE moodflow_training moodflow_nodes moodflow_engine fmt::fmt)

find_package(PkgConfig REQUIRED)
pkg_check_modules(SNDFILE_B REQUIRED IMPORTED_TARGET sndfile)
add_executable(bench_pitch pitch_bench.cpp)
target_link_libraries(bench_pitch PRIVATE moodflow_headmotion PkgConfig::SNDFILE_B fmt::fmt)

add_executable(bench_headmotion headmotion_bench.cpp)
target_compile_definitions(bench_headmotion PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_headmotion PRIVATE moodflow_headmotion fmt::fmt)
add_executable(bench_keywords keywords_bench.cpp)
target_compile_definitions(bench_keywords PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
pkg_check_modules(PS_B REQUIRED pocketsphinx)
set(_bench_ps_include "")
foreach(_d IN LISTS PS_B_INCLUDE_DIRS)
  if(EXISTS "${_d}")
    list(APPEND _bench_ps_include "${_d}")
  endif()
endforeach()
pkg_check_modules(SRC_B REQUIRED IMPORTED_TARGET samplerate)
target_include_directories(bench_keywords PRIVATE ${_bench_ps_include})
target_link_libraries(bench_keywords PRIVATE moodflow_headmotion moodflow_media ${PS_B_LINK_LIBRARIES} PkgConfig::SRC_B fmt::fmt)
add_executable(bench_headmotion_scale headmotion_scale_bench.cpp)
target_compile_definitions(bench_headmotion_scale PRIVATE MOODFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(bench_headmotion_scale PRIVATE moodflow_headmotion fmt::fmt)

add_executable(bench_retime retime_bench.cpp)
target_include_directories(bench_retime PRIVATE ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(bench_retime PRIVATE moodflow_retime moodflow_media fmt::fmt)

add_executable(bench_micro micro_bench.cpp)
target_include_directories(bench_micro PRIVATE ${PROJECT_SOURCE_DIR}/engine)
target_link_libraries(bench_micro PRIVATE moodflow_engine benchmark::benchmark_main)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/peers/CMakeLists.txt)
  add_subdirectory(peers)
endif()

add_executable(bench_gaze gaze_bench.cpp)
target_include_directories(bench_gaze PRIVATE ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(bench_gaze PRIVATE moodflow_retarget moodflow_landmarks opencv_videoio fmt::fmt)
