// Multi-channel cascade of second-order sections (biquads), streaming with persistent state.
//
// Transposed direct form II, float64 state: each channel keeps two state values per section, so
// any split of the input into blocks gives the same output as one call (scipy.signal.sosfilt).
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>

namespace gaitcast {

// Rows are sections: b0 b1 b2 a0 a1 a2 (scipy's layout); a0 must be 1 after normalisation.
using SosMatrix = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>;

class SosCascade {
 public:
  SosCascade(const SosMatrix& sos, int channels);

  int channels() const { return channels_; }
  int sections() const { return static_cast<int>(sos_.rows()); }
  const SosMatrix& sos() const { return sos_; }

  // Filters n samples of `channels` interleaved values (row-major n x C) in place.
  void process_inplace(double* data, std::size_t n);
  void reset();

 private:
  SosMatrix sos_;
  int channels_;
  // state_[(2 * section + k) * channels + ch]: channel-contiguous for the inner loop
  std::vector<double> state_;
};

}  // namespace gaitcast
