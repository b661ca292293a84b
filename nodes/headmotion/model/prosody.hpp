// Pitch cleaning and segmentation (paper §5.1), and the prosodic features the matching uses (§5.2).
//
// Cleaning: f0 outside the human range [min_f0, max_f0] becomes unvoiced; an isolated octave jump (a voiced frame
// whose f0 is more than 1.6× or less than 1/1.6× both neighbours', which agree within 1.25×) takes their mean;
// unvoiced gaps of at most `max_gap` frames between voiced frames are filled by interpolation in semitones.
// Segments: a segment runs from one voiced onset to the next (the head moves most right after a pitch onset);
// frames before the first onset belong to the first segment. Phrases: a pause (an unvoiced run) of at least
// `breath` frames ends a phrase; it also bounds drift in blending.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace moodflow::headmotion {

struct SegmentOptions {
  double min_f0 = 60.0, max_f0 = 500.0;  // Hz: the human range kept
  int max_gap = 4;                       // frames (40 ms): unvoiced gaps filled by interpolation
  int breath = 30;                       // frames (300 ms): a pause this long ends a phrase
  int contour_points = 20;               // length-normalised contour samples (Eq. 10)
};

// f0 per frame (Hz, 0 = unvoiced) cleaned as above.
std::vector<double> clean_pitch(const std::vector<double>& f0, const SegmentOptions& o = {});

struct Segment {
  int begin = 0, end = 0;    // frames [begin, end) of the utterance
  int voiced_end = 0;        // the voiced run starting at begin ends here
  int phrase = 0;            // index of its phrase
  Eigen::VectorXd geometry;  // Gd's features: min, max, range, min slope, max slope, curvature, mean, std (semitones)
  Eigen::VectorXd contour;   // the voiced run's f0 in semitones, resampled to contour_points
  int length() const { return end - begin; }
};

struct Phrase {
  int begin = 0, end = 0;  // frames; segments [first_segment, last_segment)
  int first_segment = 0, last_segment = 0;
  // Speaking rate (voiced onsets per second), mean voiced and unvoiced run length (s), f0 min, max, mean, std
  // (semitones re 100 Hz).
  Eigen::VectorXd features;
};

struct Segmentation {
  std::vector<Segment> segments;
  std::vector<Phrase> phrases;
};

// `f0`: cleaned f0 per frame at `frame_rate` frames per second.
Segmentation segment_pitch(const std::vector<double>& f0, double frame_rate, const SegmentOptions& o = {});

double semitones(double hz);  // 12 log2(hz / 100)

}  // namespace moodflow::headmotion
