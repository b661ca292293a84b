# One engine-free model library, configured and built on its own: no engine, no nodes, no other capability than the
# ones its .cmake file includes itself. The library is linked whole (every object file) into an empty program, so a
# symbol it needs from anywhere it does not declare (the engine's Status::to_string, say) fails the link. Where the
# library has unit tests of its own, they are built against it alone and run (ctest in this tree).
# scripts/model-libs.sh configures one tree per library: cmake -S tests/standalone -B DIR -DMODEL_LIB=moodflow_face
cmake_minimum_required(VERSION 3.25)
project(moodflow_model_library LANGUAGES CXX)
get_filename_component(root "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
include(${root}/cmake/compile_settings.cmake)
find_package(Threads REQUIRED)
set(MODEL_LIB "" CACHE STRING "the library: moodflow_common, _face, _landmarks, _bilinear, _shader, _retarget, _headmotion, _retime, _output, _web, _media")
set(cmake_of_moodflow_common nodes/common/common.cmake)
set(cmake_of_moodflow_face nodes/tracking/model/tracking.cmake)
set(cmake_of_moodflow_landmarks nodes/tracking/model/tracking.cmake)
set(cmake_of_moodflow_bilinear nodes/bilinear/model/bilinear.cmake)
set(cmake_of_moodflow_shader nodes/bilinear/render/shader.cmake)
set(cmake_of_moodflow_retarget nodes/retarget/model/retarget.cmake)
set(cmake_of_moodflow_headmotion nodes/headmotion/model/headmotion.cmake)
set(cmake_of_moodflow_retime nodes/retime/model/retime.cmake)
set(cmake_of_moodflow_output nodes/output/model/output.cmake)
set(cmake_of_moodflow_media nodes/io/model/media.cmake)
set(cmake_of_moodflow_web nodes/output/model/web.cmake)
if(NOT DEFINED cmake_of_${MODEL_LIB})
  message(FATAL_ERROR "MODEL_LIB='${MODEL_LIB}': not a model library")
endif()
include(${root}/${cmake_of_${MODEL_LIB}})

add_executable(links_alone ${CMAKE_CURRENT_SOURCE_DIR}/links_alone.cpp)
target_link_libraries(links_alone PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,${MODEL_LIB}>" Threads::Threads)

# The library's own unit tests (those that link nothing else).
set(tests_of_moodflow_face tests/tracking/face.cmake)
set(tests_of_moodflow_bilinear tests/bilinear/math.cmake)
set(tests_of_moodflow_retarget tests/retarget/math.cmake)
set(tests_of_moodflow_retime tests/retime/math.cmake)
if(DEFINED tests_of_${MODEL_LIB})
  find_package(GTest REQUIRED)
  include(GoogleTest)
  enable_testing()
  set(MOODFLOW_TESTS_DIR ${root}/tests)
  include(${root}/${tests_of_${MODEL_LIB}})
endif()
