# Retargeting (paper §4): the engine-free library moodflow_retarget (model/retarget.cmake) and the nodes
# nnls_retarget and expression_blend.
include(${CMAKE_CURRENT_SOURCE_DIR}/model/retarget.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_retarget)

moodflow_add_nodes(
  expression_blend.cpp
  nnls_retarget.cpp
)
