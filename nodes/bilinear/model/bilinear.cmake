# moodflow_bilinear: the engine-free expression model (paper §3.2–3.3): DTW alignment, bilinear fitting
# (Tenenbaum & Freeman), per-frame factoring. Eigen + moodflow_common. Included from nodes/bilinear/CMakeLists.txt.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
moodflow_model_library(moodflow_bilinear
  ${CMAKE_CURRENT_LIST_DIR}/bilinear.cpp
  ${CMAKE_CURRENT_LIST_DIR}/dtw.cpp
  ${CMAKE_CURRENT_LIST_DIR}/factorizer.cpp
  ${CMAKE_CURRENT_LIST_DIR}/training.cpp
)
target_link_libraries(moodflow_bilinear PUBLIC Eigen3::Eigen PRIVATE moodflow_common)
