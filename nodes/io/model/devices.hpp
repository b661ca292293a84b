// Device listings for `moodflow devices`, one function per device family (defined in nodes/io/model/v4l2_device.cpp
// and nodes/io/model/pa_stream.cpp). Human-readable text, one device per block.
#pragma once

#include <string>

namespace moodflow::io {

// Every /dev/video* capture device with its formats, frame sizes and frame rates; a line saying there
// are none when there are none.
std::string list_cameras();
// Every audio input device PortAudio sees (index, name, host API, channels, default rate).
std::string list_audio_inputs();

}  // namespace moodflow::io
