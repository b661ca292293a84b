# moodflow_retarget: the engine-free retargeting library (paper §4): rigs (ARKit built in, glTF/VRM via tinygltf),
# the geometric channels (landmarks → rig without training), keyshape selection, keymorph suggestion and checking, per-frame NNLS and blending. Included from
# nodes/retarget/CMakeLists.txt, or alone (tests/standalone).
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/../../tracking/model/tracking.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/../../bilinear/model/bilinear.cmake)
find_package(TinyGLTF REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(fmt REQUIRED)
moodflow_model_library(moodflow_retarget
  ${CMAKE_CURRENT_LIST_DIR}/contact_sheet.cpp
  ${CMAKE_CURRENT_LIST_DIR}/face_geometry.cpp
  ${CMAKE_CURRENT_LIST_DIR}/keyshapes.cpp
  ${CMAKE_CURRENT_LIST_DIR}/retargeter.cpp
  ${CMAKE_CURRENT_LIST_DIR}/rig_gltf.cpp
)
target_link_libraries(moodflow_retarget PUBLIC moodflow_common moodflow_face moodflow_bilinear opencv_core
                      PRIVATE TinyGLTF::TinyGLTF opencv_imgproc opencv_imgcodecs fmt::fmt)
