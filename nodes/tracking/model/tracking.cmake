# The engine-free tracking libraries (paper §3.1, Eq. 1–3):
#   moodflow_face       Procrustes, the eyes' opening and pupils (gaze), One Euro filter, PCA, shape-free warp, head
#                       pose, the performer model (Eq. 1–3),
#                       its bundle and the performer check. Eigen, OpenCV core/imgproc/calib3d, moodflow_common.
#   moodflow_landmarks  face detection and 68 landmarks (dlib; OpenCV objdetect for the Haar cascade), landmark CSVs.
# Of the engine, only status.hpp's inline parts.
# Included from nodes/tracking/CMakeLists.txt, or alone (tests/standalone).
# The packages are looked up only if the includer has not already, so its OpenCV_LIBS is left as it was.
if(NOT TARGET opencv_core OR NOT TARGET opencv_imgproc OR NOT TARGET opencv_calib3d)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d)
endif()

include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)

moodflow_model_library(moodflow_face
  ${CMAKE_CURRENT_LIST_DIR}/gaze.cpp
  ${CMAKE_CURRENT_LIST_DIR}/head_pose.cpp
  ${CMAKE_CURRENT_LIST_DIR}/one_euro.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pca.cpp
  ${CMAKE_CURRENT_LIST_DIR}/performer.cpp
  ${CMAKE_CURRENT_LIST_DIR}/performer_check.cpp
  ${CMAKE_CURRENT_LIST_DIR}/procrustes.cpp
  ${CMAKE_CURRENT_LIST_DIR}/warp.cpp
)
# The OpenCV targets by name (what ${OpenCV_LIBS} holds for these components), independent of the includer's list.
target_link_libraries(moodflow_face PUBLIC Eigen3::Eigen opencv_core opencv_imgproc opencv_calib3d
                      PRIVATE moodflow_common)

if(NOT TARGET opencv_objdetect)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc objdetect calib3d)
endif()
find_package(dlib REQUIRED)
if(NOT TARGET fmt::fmt)
  find_package(fmt REQUIRED)
endif()
moodflow_model_library(moodflow_landmarks
  ${CMAKE_CURRENT_LIST_DIR}/landmark_detector.cpp
  ${CMAKE_CURRENT_LIST_DIR}/landmark_csv.cpp
)
target_link_libraries(moodflow_landmarks PUBLIC moodflow_face opencv_core opencv_imgproc opencv_objdetect
                      PRIVATE dlib::dlib fmt::fmt)
# dlib's frontal face detector, decompressed once at build time (make_face_detector.cpp): reading it takes
# milliseconds where get_frontal_face_detector() takes a second at every start. Without the file (moved binary),
# the detector falls back to dlib's own.
add_executable(moodflow_make_face_detector ${CMAKE_CURRENT_LIST_DIR}/make_face_detector.cpp)
target_link_libraries(moodflow_make_face_detector PRIVATE dlib::dlib)
set(MOODFLOW_FACE_DETECTOR_DAT ${CMAKE_BINARY_DIR}/share/moodflow/frontal_face_detector.dat)
add_custom_command(OUTPUT ${MOODFLOW_FACE_DETECTOR_DAT}
                   COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/share/moodflow
                   COMMAND moodflow_make_face_detector ${MOODFLOW_FACE_DETECTOR_DAT}
                   DEPENDS moodflow_make_face_detector
                   COMMENT "dlib's frontal face detector, decompressed")
add_custom_target(moodflow_face_detector_data DEPENDS ${MOODFLOW_FACE_DETECTOR_DAT})
add_dependencies(moodflow_landmarks moodflow_face_detector_data)
target_compile_definitions(moodflow_landmarks PRIVATE MOODFLOW_FACE_DETECTOR_DAT="${MOODFLOW_FACE_DETECTOR_DAT}")
