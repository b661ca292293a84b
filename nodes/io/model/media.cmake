# moodflow_media: the engine-free media library (paper-independent I/O): FFmpeg (libav*) containers and audio tracks,
# read and written (av_mux: a video file's sound track, encoded and muxed beside its copied packets),
# libsndfile + libsamplerate for audio files and resampling, WAV writing; V4L2 cameras (ioctl + mmap streaming,
# listing for `moodflow devices`) with the MJPEG (libjpeg-turbo) / YUYV decoders; PortAudio (ALSA) sessions,
# device lookup and streams. ALSA is linked for its per-thread error handler, which keeps PortAudio's probe messages
# off stderr. V4L2 itself is kernel headers only. Included from nodes/io/CMakeLists.txt, or alone (scripts/model-libs.sh).
include_guard(GLOBAL)
include(${CMAKE_CURRENT_LIST_DIR}/../../common/common.cmake)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswresample libswscale)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
pkg_check_modules(SAMPLERATE REQUIRED IMPORTED_TARGET samplerate)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(PORTAUDIO REQUIRED IMPORTED_TARGET portaudio-2.0)
pkg_check_modules(ALSA REQUIRED IMPORTED_TARGET alsa)
if(NOT TARGET opencv_core OR NOT TARGET opencv_imgproc OR NOT TARGET opencv_imgcodecs OR NOT TARGET opencv_videoio)
  find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
endif()
if(NOT TARGET fmt::fmt)
  find_package(fmt REQUIRED)
endif()

moodflow_model_library(moodflow_media
  ${CMAKE_CURRENT_LIST_DIR}/audio_reader.cpp
  ${CMAKE_CURRENT_LIST_DIR}/av_mux.cpp
  ${CMAKE_CURRENT_LIST_DIR}/av_reader.cpp
  ${CMAKE_CURRENT_LIST_DIR}/frame_decode.cpp
  ${CMAKE_CURRENT_LIST_DIR}/pa_stream.cpp
  ${CMAKE_CURRENT_LIST_DIR}/resampler.cpp
  ${CMAKE_CURRENT_LIST_DIR}/v4l2_device.cpp
  ${CMAKE_CURRENT_LIST_DIR}/wav_writer.cpp
)
target_link_libraries(moodflow_media PUBLIC PkgConfig::LIBAV PkgConfig::SNDFILE PkgConfig::SAMPLERATE PkgConfig::TURBOJPEG
                      PkgConfig::PORTAUDIO opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio
                      PRIVATE PkgConfig::ALSA fmt::fmt ${CMAKE_DL_LIBS})
