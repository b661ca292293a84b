# moodflow_app_util: small helpers of the command line with their own unit tests (tests/train/): terminal
# progress bars and SVG plots (the training report).
add_library(moodflow_app_util STATIC moodflow/progress.cpp moodflow/svg_plot.cpp)
target_include_directories(moodflow_app_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/moodflow ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(moodflow_app_util PUBLIC fmt::fmt)

# moodflow_training: the steps of `moodflow train` (training_pipeline.hpp), shared with the expression and
# retargeting tests and benches so that they measure what the command trains.
add_library(moodflow_training STATIC moodflow/training_pipeline.cpp)
target_include_directories(moodflow_training PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/moodflow ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(moodflow_training PUBLIC moodflow_nodes moodflow_engine fmt::fmt)

# moodflow_batch: `moodflow batch`'s takes (LIST and glob parsing, names), its state on the output folder and its Slurm
# scripts, with their own unit tests (tests/batch/). LISTs are CSV, read with libcsv (Debian libcsv-dev).
find_path(CSV_INCLUDE_DIR csv.h REQUIRED)
find_library(CSV_LIBRARY csv REQUIRED)
add_library(moodflow_batch STATIC moodflow/batch_takes.cpp moodflow/batch_store.cpp moodflow/batch_slurm.cpp)
target_include_directories(moodflow_batch PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/moodflow ${PROJECT_SOURCE_DIR}/include PRIVATE ${CSV_INCLUDE_DIR})
target_include_directories(moodflow_batch PRIVATE ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(moodflow_batch PUBLIC moodflow_engine fmt::fmt nlohmann_json::nlohmann_json PRIVATE moodflow_common ${CSV_LIBRARY})

add_executable(moodflow moodflow/main.cpp moodflow/batch.cpp moodflow/commands.cpp moodflow/keymorphs.cpp moodflow/headmotion.cpp moodflow/train.cpp
               moodflow/report.cpp moodflow/retime.cpp moodflow/animate.cpp moodflow/view.cpp moodflow/enroll.cpp)
target_compile_definitions(moodflow PRIVATE MOODFLOW_GRAPHS_DIR="${PROJECT_SOURCE_DIR}/graphs")
find_package(tomlplusplus REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs highgui)
target_include_directories(moodflow PRIVATE ${PROJECT_SOURCE_DIR}/nodes)
target_link_libraries(moodflow PRIVATE moodflow_batch moodflow_training moodflow_nodes moodflow_engine moodflow_app_util CLI11::CLI11 fmt::fmt spdlog::spdlog
                      tomlplusplus::tomlplusplus opencv_core opencv_imgproc opencv_imgcodecs opencv_highgui)
