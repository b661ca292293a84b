# Face tracking (paper §3.1): detection, 68 landmarks, the person-specific shape and texture model. The engine-free
# libraries moodflow_face and moodflow_landmarks (model/tracking.cmake) and the nodes.
find_package(OpenCV REQUIRED COMPONENTS core imgproc objdetect calib3d)
include(${CMAKE_CURRENT_SOURCE_DIR}/model/tracking.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_landmarks moodflow_face)

moodflow_add_nodes(
  face_tracker.cpp
  landmarks_file.cpp
)
