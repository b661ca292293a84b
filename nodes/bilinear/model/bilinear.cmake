# moodflow_bilinear: the engine-free expression model (paper §3.2–3.3): DTW alignment, bilinear fitting
# (Tenenbaum & Freeman), per-frame factoring. Eigen + moodflow_common. Included from nodes/bilinear/CMakeLists.txt.
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
add_library(moodflow_bilinear STATIC
  ${CMAKE_CURRENT_LIST_DIR}/bilinear.cpp
  ${CMAKE_CURRENT_LIST_DIR}/dtw.cpp
  ${CMAKE_CURRENT_LIST_DIR}/factorizer.cpp
  ${CMAKE_CURRENT_LIST_DIR}/training.cpp
)
target_include_directories(moodflow_bilinear PUBLIC ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/include)
target_compile_features(moodflow_bilinear PUBLIC cxx_std_20)
set_target_properties(moodflow_bilinear PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(moodflow_bilinear PUBLIC Eigen3::Eigen PRIVATE moodflow_common)
