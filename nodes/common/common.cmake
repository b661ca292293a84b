# moodflow_common: engine-free helpers shared by the model libraries: the named-matrix model file, the
# performer bundle manifest, NNLS (Lawson–Hanson). Eigen + toml++. Included once, from nodes/CMakeLists.txt (or a test tree).
# moodflow_model_library(NAME SOURCE...): a static engine-free library as every capability has one: its headers
# found from nodes/ and include/, C++20, position-independent (it ends up in the nodes' OBJECT library).
include_guard(GLOBAL)
get_filename_component(_moodflow_root "${CMAKE_CURRENT_LIST_DIR}/../.." ABSOLUTE)
set(MOODFLOW_ROOT_DIR "${_moodflow_root}" CACHE INTERNAL "the moodflow source tree (for the model libraries' include paths)")
function(moodflow_model_library name)
  add_library(${name} STATIC ${ARGN})
  target_include_directories(${name} PUBLIC ${MOODFLOW_ROOT_DIR}/nodes ${MOODFLOW_ROOT_DIR}/include)
  target_compile_features(${name} PUBLIC cxx_std_20)
  set_target_properties(${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

if(NOT TARGET moodflow_common)
  if(NOT TARGET Eigen3::Eigen)
    find_package(Eigen3 3.4 REQUIRED NO_MODULE)
  endif()
  if(NOT TARGET tomlplusplus::tomlplusplus)
    find_package(tomlplusplus REQUIRED)
  endif()
  moodflow_model_library(moodflow_common
    ${CMAKE_CURRENT_LIST_DIR}/binary_file.cpp
    ${CMAKE_CURRENT_LIST_DIR}/matrix_file.cpp
    ${CMAKE_CURRENT_LIST_DIR}/bundle_manifest.cpp
    ${CMAKE_CURRENT_LIST_DIR}/mfcc.cpp
    ${CMAKE_CURRENT_LIST_DIR}/nnls.cpp
    ${CMAKE_CURRENT_LIST_DIR}/rig.cpp
  )
  target_link_libraries(moodflow_common PUBLIC Eigen3::Eigen tomlplusplus::tomlplusplus)
endif()
