// Keyshape crops and contact sheets (see contact_sheet.hpp).
#include "retarget/model/contact_sheet.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace moodflow::retarget {

Status write_keyshape_images(const std::string& bundle_dir, KeyshapeSet& set, const std::vector<KeyshapeFrame>& frames) {
  if (frames.size() != set.keyshapes.size()) return invalid_argument("keyshape images: one frame per keyshape");
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(bundle_dir) / "keyshapes";
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return io_error(dir.string() + ": cannot create: " + ec.message());
  constexpr int kTile = 160;
  std::vector<cv::Mat> tiles;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const KeyshapeFrame& f = frames[i];
    if (f.image.empty() || f.points.empty()) return invalid_argument("keyshape images: empty frame or landmarks");
    cv::Mat bgr;
    if (f.image.channels() == 1) {
      cv::cvtColor(f.image, bgr, cv::COLOR_GRAY2BGR);
    } else {
      bgr = f.image.clone();
    }
    for (const auto& p : f.points) cv::circle(bgr, p, std::max(1, bgr.cols / 320), cv::Scalar(0, 255, 0), -1, cv::LINE_AA);
    const cv::Rect box = cv::boundingRect(f.points);
    const int side = static_cast<int>(1.3 * std::max(box.width, box.height));
    cv::Rect crop(box.x + box.width / 2 - side / 2, box.y + box.height / 2 - side / 2, side, side);
    crop &= cv::Rect(0, 0, bgr.cols, bgr.rows);
    cv::Mat tile;
    cv::resize(bgr(crop), tile, cv::Size(kTile, kTile), 0, 0, cv::INTER_AREA);
    const std::string rel = fmt::format("keyshapes/{}_{:02}.png", set.expression, i);
    if (!cv::imwrite((fs::path(bundle_dir) / rel).string(), tile)) return io_error((fs::path(bundle_dir) / rel).string() + ": cannot write");
    set.keyshapes[i].image = rel;
    cv::Mat labelled = tile.clone();
    cv::rectangle(labelled, cv::Rect(0, kTile - 18, kTile, 18), cv::Scalar(0, 0, 0), -1);
    cv::putText(labelled, fmt::format("{} {} f{}", i, set.keyshapes[i].clip, set.keyshapes[i].frame), cv::Point(4, kTile - 5),
                cv::FONT_HERSHEY_SIMPLEX, 0.33, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    tiles.push_back(labelled);
  }
  const int cols = 5, rows = static_cast<int>((tiles.size() + cols - 1) / cols);
  cv::Mat sheet(rows * kTile, cols * kTile, CV_8UC3, cv::Scalar(40, 40, 40));
  for (std::size_t i = 0; i < tiles.size(); ++i) {
    tiles[i].copyTo(sheet(cv::Rect(static_cast<int>(i % cols) * kTile, static_cast<int>(i / cols) * kTile, kTile, kTile)));
  }
  const fs::path sheet_path = dir / (set.expression + "_sheet.png");
  if (!cv::imwrite(sheet_path.string(), sheet)) return io_error(sheet_path.string() + ": cannot write");
  return Status::ok();
}

}  // namespace moodflow::retarget
