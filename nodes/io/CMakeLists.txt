# Media I/O: files, devices, the recorder. The engine-free library moodflow_media (model/media.cmake) and the nodes.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
include(${CMAKE_CURRENT_SOURCE_DIR}/model/media.cmake)
target_link_libraries(moodflow_nodes PUBLIC moodflow_media)

moodflow_add_nodes(
  audio_file.cpp
  av_skew.cpp
  media_file.cpp
  portaudio_input.cpp
  portaudio_output.cpp
  recorder.cpp
  recording.cpp
  v4l2_camera.cpp
  video_file.cpp
)
