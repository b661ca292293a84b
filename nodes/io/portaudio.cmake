# PortAudio (ALSA): the portaudio_input/portaudio_output nodes, and media/pa_stream.cpp in moodflow_media
# (session, device lookup, streams, `moodflow devices` listing). ALSA is linked for its per-thread error
# handler, which keeps PortAudio's probe messages off stderr. Included by nodes/io/CMakeLists.txt.
pkg_check_modules(PORTAUDIO REQUIRED IMPORTED_TARGET portaudio-2.0)
pkg_check_modules(ALSA REQUIRED IMPORTED_TARGET alsa)

target_sources(moodflow_media PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/media/pa_stream.cpp)
target_link_libraries(moodflow_media PUBLIC PkgConfig::PORTAUDIO PRIVATE PkgConfig::ALSA fmt::fmt ${CMAKE_DL_LIBS})

moodflow_add_nodes(portaudio_input.cpp portaudio_output.cpp)
