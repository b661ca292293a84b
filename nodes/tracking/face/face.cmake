# moodflow_face: the engine-free tracking math (paper §3.1, Eq. 1–3): Procrustes, One Euro filter, PCA, shape-free
# warp, head pose, the performer model (Eq. 1–3) and its bundle. Eigen + OpenCV core/imgproc/calib3d, toml++; of the engine, only status.hpp's inline parts.
# Included from nodes/tracking/CMakeLists.txt. Paths: CMAKE_CURRENT_LIST_DIR (this folder), PROJECT_SOURCE_DIR (repo).
# The packages are looked up only if the includer has not already, so its OpenCV_LIBS is left as it was.
if(NOT TARGET Eigen3::Eigen)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()
if(NOT TARGET tomlplusplus::tomlplusplus)
  find_package(tomlplusplus REQUIRED)
endif()
if(NOT TARGET opencv_core OR NOT TARGET opencv_imgproc OR NOT TARGET opencv_calib3d)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d)
endif()

include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)

add_library(moodflow_face STATIC
  ${CMAKE_CURRENT_LIST_DIR}/head_pose.cpp
  ${CMAKE_CURRENT_LIST_DIR}/one_euro.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pca.cpp
  ${CMAKE_CURRENT_LIST_DIR}/performer.cpp
  ${CMAKE_CURRENT_LIST_DIR}/procrustes.cpp
  ${CMAKE_CURRENT_LIST_DIR}/warp.cpp
)
target_include_directories(moodflow_face PUBLIC ${PROJECT_SOURCE_DIR}/nodes ${PROJECT_SOURCE_DIR}/include)
target_compile_features(moodflow_face PUBLIC cxx_std_20)
# Linked into the OBJECT library moodflow_nodes, which may end up in shared objects.
set_target_properties(moodflow_face PROPERTIES POSITION_INDEPENDENT_CODE ON)
# The OpenCV targets by name (what ${OpenCV_LIBS} holds for these components), independent of the includer's list.
target_link_libraries(moodflow_face PUBLIC Eigen3::Eigen opencv_core opencv_imgproc opencv_calib3d
                      PRIVATE moodflow_common)
