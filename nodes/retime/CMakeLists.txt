# Retiming (paper §6): the engine-free library moodflow_retime (model/retime.cmake) and the node retime.
include(${CMAKE_CURRENT_SOURCE_DIR}/model/retime.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_retime)

moodflow_add_nodes(
  retime.cpp
)
