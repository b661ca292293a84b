# moodflow_headmotion: the engine-free head-motion-from-speech library (paper §5): pitch (Boersma's AC method),
# segmentation, the motion database, matching, trellis, decoders, blending.
# Eigen (its FFT module). Included from nodes/headmotion/CMakeLists.txt.
if(NOT TARGET Eigen3::Eigen)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
add_library(moodflow_headmotion STATIC
  ${CMAKE_CURRENT_LIST_DIR}/motion.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pitch.cpp
  ${CMAKE_CURRENT_LIST_DIR}/prosody.cpp
  ${CMAKE_CURRENT_LIST_DIR}/sources.cpp
)
target_include_directories(moodflow_headmotion PUBLIC ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/include)
target_compile_features(moodflow_headmotion PUBLIC cxx_std_20)
set_target_properties(moodflow_headmotion PROPERTIES POSITION_INDEPENDENT_CODE ON)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HM_SNDFILE REQUIRED IMPORTED_TARGET sndfile)
target_link_libraries(moodflow_headmotion PUBLIC Eigen3::Eigen PRIVATE moodflow_common PkgConfig::HM_SNDFILE)
