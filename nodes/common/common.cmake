# moodflow_common: engine-free helpers shared by the model libraries: the named-matrix model file, the
# performer bundle manifest, NNLS (Lawson–Hanson). Eigen + toml++. Included once, from nodes/CMakeLists.txt (or a test tree).
if(NOT TARGET moodflow_common)
  if(NOT TARGET Eigen3::Eigen)
    find_package(Eigen3 3.4 REQUIRED NO_MODULE)
  endif()
  if(NOT TARGET tomlplusplus::tomlplusplus)
    find_package(tomlplusplus REQUIRED)
  endif()
  add_library(moodflow_common STATIC
    ${CMAKE_CURRENT_LIST_DIR}/matrix_file.cpp
    ${CMAKE_CURRENT_LIST_DIR}/bundle_manifest.cpp
    ${CMAKE_CURRENT_LIST_DIR}/nnls.cpp
  )
  target_include_directories(moodflow_common PUBLIC ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/include)
  target_compile_features(moodflow_common PUBLIC cxx_std_20)
  set_target_properties(moodflow_common PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(moodflow_common PUBLIC Eigen3::Eigen tomlplusplus::tomlplusplus)
endif()
