# moodflow_headmotion: the engine-free head-motion-from-speech library (paper §5): pitch (Boersma's AC method),
# segmentation, the motion database, matching, trellis, decoders, blending.
# Eigen (its FFT module), libsndfile, PocketSphinx, libsamplerate. Included from nodes/headmotion/CMakeLists.txt.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
moodflow_model_library(moodflow_headmotion
  ${CMAKE_CURRENT_LIST_DIR}/blend.cpp
  ${CMAKE_CURRENT_LIST_DIR}/bvh.cpp
  ${CMAKE_CURRENT_LIST_DIR}/database.cpp
  ${CMAKE_CURRENT_LIST_DIR}/evaluate.cpp
  ${CMAKE_CURRENT_LIST_DIR}/gesture.cpp
  ${CMAKE_CURRENT_LIST_DIR}/keywords.cpp
  ${CMAKE_CURRENT_LIST_DIR}/trellis.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pitch.cpp
  ${CMAKE_CURRENT_LIST_DIR}/prosody.cpp
  ${CMAKE_CURRENT_LIST_DIR}/sources.cpp
  ${CMAKE_CURRENT_LIST_DIR}/synthesizer.cpp
)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HM_SNDFILE REQUIRED IMPORTED_TARGET sndfile)
# Keyword spotting (keywords.cpp): CMU PocketSphinx (Debian libpocketsphinx-dev, model pocketsphinx-en-us) and
# libsamplerate for its 16 kHz. (Not an imported target: Debian's pocketsphinx.pc names /usr/include/sphinxbase,
# which does not exist; the headers are in /usr/include/<multiarch>/sphinxbase, also listed. The existing
# directories are kept.)
pkg_check_modules(HM_POCKETSPHINX REQUIRED pocketsphinx)
set(_moodflow_ps_include "")
foreach(_d IN LISTS HM_POCKETSPHINX_INCLUDE_DIRS)
  if(EXISTS "${_d}")
    list(APPEND _moodflow_ps_include "${_d}")
  endif()
endforeach()
pkg_check_modules(HM_SAMPLERATE REQUIRED IMPORTED_TARGET samplerate)
if(NOT TARGET fmt::fmt)
  find_package(fmt REQUIRED)
endif()
target_link_libraries(moodflow_headmotion PUBLIC Eigen3::Eigen PRIVATE moodflow_common PkgConfig::HM_SNDFILE ${HM_POCKETSPHINX_LINK_LIBRARIES} PkgConfig::HM_SAMPLERATE fmt::fmt)
target_include_directories(moodflow_headmotion PRIVATE ${_moodflow_ps_include})
