# moodflow_retime: the engine-free retiming (paper §6: the animation's timing warped to new speech): speech
# features (MFCCs of common/mfcc.hpp, energy, deltas), voice activity, the banded DTW and the time map
# (retime.cpp: Eigen + moodflow_common), and the same for two files (recordings.cpp: their audio through
# moodflow_media). Included from nodes/retime/CMakeLists.txt.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
include(${CMAKE_CURRENT_LIST_DIR}/../../io/model/media.cmake)
moodflow_model_library(moodflow_retime ${CMAKE_CURRENT_LIST_DIR}/retime.cpp ${CMAKE_CURRENT_LIST_DIR}/recordings.cpp)
target_link_libraries(moodflow_retime PUBLIC Eigen3::Eigen PRIVATE moodflow_common moodflow_media)
