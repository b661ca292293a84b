# Retiming tests: the engine-free library against synthetic speech with a known warp (math.cmake).
include(${CMAKE_CURRENT_SOURCE_DIR}/math.cmake)
