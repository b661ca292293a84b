# V4L2 cameras: the v4l2_camera node, and in the engine-free media library the device class (ioctl +
# mmap streaming, listing for `moodflow devices`) and the MJPEG (libjpeg-turbo) / YUYV decoders.
# Included by nodes/io/CMakeLists.txt after moodflow_media exists. V4L2 itself is kernel headers only.
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)

target_sources(moodflow_media PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/media/v4l2_device.cpp
  ${CMAKE_CURRENT_LIST_DIR}/media/frame_decode.cpp
)
target_link_libraries(moodflow_media PUBLIC PkgConfig::TURBOJPEG PRIVATE fmt::fmt)

moodflow_add_nodes(v4l2_camera.cpp)
