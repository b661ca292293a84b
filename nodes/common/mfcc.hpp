// Mel-frequency cepstral coefficients of mono speech, shared by the training alignment (bilinear) and retiming.
// A frame: a Hamming window (25 ms by default) centred on a time, zero-padded where it runs off the signal, the
// power spectrum of a 512-point FFT, triangular mel bands over 80 Hz .. min(7600, rate/2) Hz, log, DCT-II;
// c1..c_n kept (c0 dropped: loudness is not speech content). log_energy() is the frame's windowed energy in dB,
// for voice activity and, as a separate feature, for loudness contours.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <memory>
#include <vector>

namespace moodflow {

struct MfccOptions {
  int coefficients = 12;   // c1 .. c_n
  double window_s = 0.025;
  int bands = 26;
  double low_hz = 80, high_hz = 7600;  // high is capped at rate / 2
};

class MfccAnalyzer {
 public:
  MfccAnalyzer(int rate, const MfccOptions& options = {});
  ~MfccAnalyzer();
  MfccAnalyzer(MfccAnalyzer&&) noexcept;
  MfccAnalyzer& operator=(MfccAnalyzer&&) noexcept;
  int coefficients() const noexcept { return options_.coefficients; }
  // The frame centred on sample `centre` of samples[0, n): its cepstrum into `out` (coefficients() values) and
  // its energy in dB (10 log10 of the mean windowed power, −100 dB for silence).
  void frame(const float* samples, long n, long centre, double* out, double* log_energy_db);

 private:
  struct Fft;
  MfccOptions options_;
  int win_ = 0;
  Eigen::MatrixXd filters_, dct_;
  Eigen::VectorXd hamming_, power_, logmel_;
  std::vector<double> buf_;
  std::vector<std::complex<double>> spec_;
  std::unique_ptr<Fft> fft_;
};

// One row of c1..c_n per time in `times_s` (seconds from the first sample).
Eigen::MatrixXd mfcc_at(const std::vector<float>& samples, int rate, const std::vector<double>& times_s,
                        int coefficients = 12);

}  // namespace moodflow
