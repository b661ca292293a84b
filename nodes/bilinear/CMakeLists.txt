# Expression model (paper §3.2–3.3): the engine-free library moodflow_bilinear (model/bilinear.cmake) and the
# nodes bilinear_factor and expression_shader.
include(${CMAKE_CURRENT_SOURCE_DIR}/model/bilinear.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_bilinear)

include(${CMAKE_CURRENT_SOURCE_DIR}/render/shader.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_shader)

moodflow_add_nodes(
  bilinear_factor.cpp
  expression_shader.cpp
)
