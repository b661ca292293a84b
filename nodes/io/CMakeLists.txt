# Media I/O: files, devices, the recorder. FFmpeg (libav*) for containers and audio tracks, libsndfile +
# libsamplerate for audio files, OpenCV videoio for video files, V4L2 and PortAudio for devices.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswresample libswscale)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
pkg_check_modules(SAMPLERATE REQUIRED IMPORTED_TARGET samplerate)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)

# The engine-free media library (readers, writers, resampling), unit-tested alone.
add_library(moodflow_media STATIC
  media/audio_reader.cpp
  media/av_reader.cpp
  media/resampler.cpp
  media/wav_writer.cpp
)
target_include_directories(moodflow_media PUBLIC ${PROJECT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(moodflow_media PUBLIC PkgConfig::LIBAV PkgConfig::SNDFILE PkgConfig::SAMPLERATE ${OpenCV_LIBS})
target_link_libraries(moodflow_nodes PUBLIC moodflow_media)
target_include_directories(moodflow_nodes PRIVATE ${PROJECT_SOURCE_DIR}/nodes)

moodflow_add_nodes(
  audio_file.cpp
  av_skew.cpp
  media_file.cpp
  recorder.cpp
  recording.cpp
  video_file.cpp
)

# Device nodes, each family with its own files and libraries.
include(${CMAKE_CURRENT_SOURCE_DIR}/v4l2.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/portaudio.cmake)
