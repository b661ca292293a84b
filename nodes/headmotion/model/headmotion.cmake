# moodflow_headmotion: the engine-free head-motion-from-speech library (paper §5): pitch (Boersma's AC method),
# segmentation, the motion database, matching, trellis, decoders, blending.
# Eigen (its FFT module). Included from nodes/headmotion/CMakeLists.txt.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
moodflow_model_library(moodflow_headmotion
  ${CMAKE_CURRENT_LIST_DIR}/blend.cpp
  ${CMAKE_CURRENT_LIST_DIR}/bvh.cpp
  ${CMAKE_CURRENT_LIST_DIR}/database.cpp
  ${CMAKE_CURRENT_LIST_DIR}/evaluate.cpp
  ${CMAKE_CURRENT_LIST_DIR}/gesture.cpp
  ${CMAKE_CURRENT_LIST_DIR}/trellis.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pitch.cpp
  ${CMAKE_CURRENT_LIST_DIR}/prosody.cpp
  ${CMAKE_CURRENT_LIST_DIR}/sources.cpp
  ${CMAKE_CURRENT_LIST_DIR}/synthesizer.cpp
)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HM_SNDFILE REQUIRED IMPORTED_TARGET sndfile)
if(NOT TARGET fmt::fmt)
  find_package(fmt REQUIRED)
endif()
target_link_libraries(moodflow_headmotion PUBLIC Eigen3::Eigen PRIVATE moodflow_common PkgConfig::HM_SNDFILE fmt::fmt)
