// Device listing for `moodflow devices`: each device family fills in its own function (v4l2_camera.cpp,
// portaudio_input.cpp). Human-readable text, one device per block.
#pragma once

#include <string>

namespace moodflow::io {

// Every /dev/video* capture device with its formats, frame sizes and frame rates; a line saying there
// are none when there are none.
std::string list_cameras();
// Every audio input device PortAudio sees (index, name, host API, channels, default rate).
std::string list_audio_inputs();

}  // namespace moodflow::io
