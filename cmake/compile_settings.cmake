# The compiler settings every moodflow tree builds with: the top-level project and tests/standalone (a model library
# built alone) include this, so both compile the same sources the same way (and ccache can reuse one for the other).
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()
add_compile_options(-Wall -Wextra -Wpedantic -Wno-missing-field-initializers)
