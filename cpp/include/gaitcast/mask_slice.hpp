// The activation mask slice and the activation filter, exactly as the training side computes them
// (gaitcast.data.masks.mask_slice and the filter in docs/model.md), so the runtime's model input is
// the one the network was trained on.
#pragma once

#include <cstddef>
#include <vector>

namespace gaitcast {

// A principal activation mask: `bins` phase bins x `channels`, row-major, bin k centred at
// phase (k + 0.5) / bins.
class ActivationMask {
 public:
  ActivationMask(std::vector<double> values, int bins, int channels);

  int bins() const { return bins_; }
  int channels() const { return channels_; }
  double at(int bin, int channel) const { return values_[static_cast<std::size_t>(bin) * channels_ + channel]; }

  // Cut the mask between two gait phases (wrapping at 1; equal phases = a whole cycle), resample it
  // to `length` points with linear interpolation between bin centres, and write it channels-first
  // (out[c * length + i]). Float64 arithmetic, float32 result. Never allocates.
  void slice_channels_first(double phase_start, double phase_end, int length, float* out) const;

 private:
  std::vector<double> values_;
  int bins_;
  int channels_;
};

// filtered = x * m / (sqrt(mean(m^2)) + 1e-6), element-wise over n values (x, m, out channels-first;
// out may alias x). Returns the slice's RMS.
double activation_filter(const float* x, const float* m, std::size_t n, float* out);

}  // namespace gaitcast
