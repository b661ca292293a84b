# moodflow_retime: the engine-free retiming (paper §6: the animation's timing warped to new speech): speech
# features (MFCCs of common/mfcc.hpp, energy, deltas), voice activity, the banded DTW and the time map.
# Eigen + moodflow_common. Included from nodes/retime/CMakeLists.txt.
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
moodflow_model_library(moodflow_retime ${CMAKE_CURRENT_LIST_DIR}/retime.cpp)
target_link_libraries(moodflow_retime PUBLIC Eigen3::Eigen PRIVATE moodflow_common)
