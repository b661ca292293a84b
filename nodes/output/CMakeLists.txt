# Outputs (the product's sinks): files and network senders for avatar apps. liblo for OSC (VMC protocol); the
# engine-free glTF animation library moodflow_output (model/output.cmake, tinygltf); video_writer muxes its sound
# with the media library's FFmpeg code (moodflow_media, nodes/io/model/av_mux.hpp); web_monitor serves its page with
# moodflow_web (model/web.cmake, Boost.Beast).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBLO REQUIRED IMPORTED_TARGET liblo)
include(${CMAKE_CURRENT_SOURCE_DIR}/model/output.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/model/web.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/../io/model/media.cmake)
find_package(OpenCV REQUIRED COMPONENTS core imgproc videoio highgui)
target_link_libraries(moodflow_nodes PUBLIC PkgConfig::LIBLO moodflow_output moodflow_web moodflow_media nlohmann_json::nlohmann_json opencv_videoio
                      opencv_highgui)
# output::Window, the display thread behind the preview's window and moodflow enroll's (window.hpp).
target_sources(moodflow_nodes PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/window.cpp)
moodflow_add_nodes(
  bvh_export.cpp
  csv_writer.cpp
  gltf_export.cpp
  jsonl_writer.cpp
  preview.cpp
  video_writer.cpp
  vmc_sender.cpp
  web_monitor.cpp
)
