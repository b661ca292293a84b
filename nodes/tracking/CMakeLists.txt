# Face tracking (paper §3.1): detection, 68 landmarks, the person-specific shape and texture model.
# The engine-free libraries: moodflow_face (Procrustes, PCA, One Euro, piecewise-affine warp, head pose;
# face/face.cmake) and moodflow_landmarks (dlib detection + shape predictor).
find_package(OpenCV REQUIRED COMPONENTS core imgproc objdetect calib3d)
find_package(dlib REQUIRED)

add_library(moodflow_landmarks STATIC face/landmark_detector.cpp face/landmark_csv.cpp)
target_include_directories(moodflow_landmarks PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/nodes)
include(${CMAKE_CURRENT_SOURCE_DIR}/face/face.cmake)
target_link_libraries(moodflow_landmarks PUBLIC ${OpenCV_LIBS} moodflow_face PRIVATE dlib::dlib fmt::fmt)
target_link_libraries(moodflow_nodes PUBLIC moodflow_landmarks)
target_link_libraries(moodflow_nodes PUBLIC moodflow_face)

moodflow_add_nodes(
  face_tracker.cpp
  landmarks_file.cpp
)
