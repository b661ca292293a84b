# moodflow_output: the engine-free glTF animation writer and the reference head (tinygltf). Included from
# nodes/output/CMakeLists.txt. The channel-name rules it matches morph targets by are moodflow_common's (rig.hpp).
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
find_package(TinyGLTF REQUIRED)
find_package(fmt REQUIRED)
moodflow_model_library(moodflow_output ${CMAKE_CURRENT_LIST_DIR}/gltf_animation.cpp)
target_link_libraries(moodflow_output PUBLIC moodflow_common PRIVATE TinyGLTF::TinyGLTF fmt::fmt)
