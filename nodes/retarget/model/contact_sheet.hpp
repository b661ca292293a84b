// Keyshape images for the artist (paper Fig. 3): a crop of each keyshape's frame with its landmarks drawn, and a
// contact sheet per expression (a grid of the crops, labelled with their index, clip and frame), written into
// the bundle (keyshapes/EXPRESSION_NN.png, keyshapes/EXPRESSION_sheet.png). The keyshapes' `image` fields are set.
#pragma once

#include <moodflow/status.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "retarget/model/keyshapes.hpp"

namespace moodflow::retarget {

struct KeyshapeFrame {
  cv::Mat image;                    // the frame (BGR or gray)
  std::vector<cv::Point2f> points;  // its landmarks in image pixels
};

// frames: one per keyshape of `set`, same order.
Status write_keyshape_images(const std::string& bundle_dir, KeyshapeSet& set, const std::vector<KeyshapeFrame>& frames);

}  // namespace moodflow::retarget
