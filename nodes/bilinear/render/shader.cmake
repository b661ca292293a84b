# moodflow_shader: the expression shader's renderer (paper Fig. 2): the performer's face re-rendered through the PCA
# bases with another expression. OpenCV + the face model. Included from nodes/bilinear/CMakeLists.txt, or alone.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/../../tracking/model/tracking.cmake)
moodflow_model_library(moodflow_shader ${CMAKE_CURRENT_LIST_DIR}/face_morph.cpp)
target_link_libraries(moodflow_shader PUBLIC moodflow_face)
