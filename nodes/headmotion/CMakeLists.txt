# Head motion from speech (paper §5): the engine-free library moodflow_headmotion (model/headmotion.cmake) and the
# node pitch_tracker.
include(${CMAKE_CURRENT_SOURCE_DIR}/model/headmotion.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_headmotion)

moodflow_add_nodes(
  head_motion.cpp
  keyword_spotter.cpp
  pitch_tracker.cpp
  pose_select.cpp
)
