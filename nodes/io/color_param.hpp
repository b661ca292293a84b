// The `color` parameter of the file sources (video_file, media_file): the pixel format their frames are emitted in.
#pragma once

#include "moodflow/params.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow::io {

inline constexpr ChoiceParam kColorParam{
    "color",
    PixelFormat::kBgr8,
    {{"bgr", PixelFormat::kBgr8}, {"rgb", PixelFormat::kRgb8}, {"gray", PixelFormat::kGray8}},
    "pixel format of the frames"};

}  // namespace moodflow::io
