#include "gaitcast/mask_slice.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace gaitcast {

namespace {
double wrap01(double p) {
  double r = std::fmod(p, 1.0);
  return r < 0 ? r + 1.0 : r;
}
}  // namespace

ActivationMask::ActivationMask(std::vector<double> values, int bins, int channels)
    : values_(std::move(values)), bins_(bins), channels_(channels) {
  if (bins < 2 || channels < 1)
    throw std::invalid_argument("activation mask: needs >= 2 phase bins and >= 1 channel, got " +
                                std::to_string(bins) + " x " + std::to_string(channels));
  if (values_.size() != static_cast<std::size_t>(bins) * channels)
    throw std::invalid_argument("activation mask: " + std::to_string(values_.size()) + " values for " +
                                std::to_string(bins) + " bins x " + std::to_string(channels) + " channels");
  for (double v : values_)
    if (!std::isfinite(v)) throw std::invalid_argument("activation mask: contains a non-finite value");
}

void ActivationMask::slice_channels_first(double phase_start, double phase_end, int length, float* out) const {
  double span = wrap01(phase_end - phase_start);
  if (span < 1e-6) span = 1.0;
  const double denom = length > 1 ? static_cast<double>(length - 1) : 1.0;
  for (int i = 0; i < length; ++i) {
    const double p = wrap01(phase_start + span * i / denom);
    const double x = p * bins_ - 0.5;
    const double k0f = std::floor(x);
    const double w = x - k0f;
    int k0 = static_cast<int>(k0f) % bins_;
    if (k0 < 0) k0 += bins_;
    const int k1 = (k0 + 1) % bins_;
    const double* r0 = &values_[static_cast<std::size_t>(k0) * channels_];
    const double* r1 = &values_[static_cast<std::size_t>(k1) * channels_];
    for (int c = 0; c < channels_; ++c)
      out[static_cast<std::size_t>(c) * length + i] = static_cast<float>((1.0 - w) * r0[c] + w * r1[c]);
  }
}

double activation_filter(const float* x, const float* m, std::size_t n, float* out) {
  double ss = 0.0;
  for (std::size_t i = 0; i < n; ++i) ss += static_cast<double>(m[i]) * m[i];
  const double rms = n ? std::sqrt(ss / static_cast<double>(n)) : 0.0;
  // x * m in float32, the division in float64: what the training side's numpy computes.
  const double scale = 1.0 / (rms + 1e-6);
  for (std::size_t i = 0; i < n; ++i) out[i] = static_cast<float>(static_cast<double>(x[i] * m[i]) * scale);
  return rms;
}

}  // namespace gaitcast
