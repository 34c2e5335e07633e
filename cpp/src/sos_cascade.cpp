#include "gaitcast/sos_cascade.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

namespace gaitcast {

SosCascade::SosCascade(const SosMatrix& sos, int channels) : sos_(sos), channels_(channels) {
  if (channels < 1) throw std::invalid_argument("SosCascade: channels must be >= 1, got " + std::to_string(channels));
  for (Eigen::Index s = 0; s < sos_.rows(); ++s) {
    const double a0 = sos_(s, 3);
    if (!std::isfinite(a0) || a0 == 0.0)
      throw std::invalid_argument("SosCascade: section " + std::to_string(s) + " has a0 = 0 or non-finite");
    if (!sos_.row(s).allFinite())
      throw std::invalid_argument("SosCascade: section " + std::to_string(s) + " has non-finite coefficients");
    sos_.row(s) /= a0;
  }
  state_.assign(static_cast<std::size_t>(channels_) * sos_.rows() * 2, 0.0);
}

void SosCascade::reset() { std::fill(state_.begin(), state_.end(), 0.0); }

void SosCascade::process_inplace(double* data, std::size_t n) {
  const int S = sections();
  const std::size_t C = static_cast<std::size_t>(channels_);
  // Section-outer, sample-middle, channel-inner: the channels are independent recursions, so the
  // inner loop over them runs in parallel (SIMD/ILP) instead of one latency-bound chain at a time.
  for (int s = 0; s < S; ++s) {
    const double b0 = sos_(s, 0), b1 = sos_(s, 1), b2 = sos_(s, 2);
    const double a1 = sos_(s, 4), a2 = sos_(s, 5);
    double* __restrict z0 = state_.data() + (2 * static_cast<std::size_t>(s)) * C;
    double* __restrict z1 = z0 + C;
    double* x = data;
    for (std::size_t i = 0; i < n; ++i, x += C) {
      for (std::size_t c = 0; c < C; ++c) {
        const double xi = x[c];
        const double y = b0 * xi + z0[c];
        z0[c] = b1 * xi - a1 * y + z1[c];
        z1[c] = b2 * xi - a2 * y;
        x[c] = y;
      }
    }
  }
}

}  // namespace gaitcast
