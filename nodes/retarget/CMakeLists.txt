# Retargeting (paper §4): the engine-free library moodflow_retarget (model/retarget.cmake) and the nodes
# nnls_retarget, expression_blend and face_channels.
include(${CMAKE_CURRENT_SOURCE_DIR}/model/retarget.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_retarget)

moodflow_add_nodes(
  expression_blend.cpp
  face_channels.cpp
  nnls_retarget.cpp
)
