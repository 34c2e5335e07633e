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
  const int C = channels_;
  // Section-outer, sample-inner per channel keeps the state and coefficients in registers.
  for (int c = 0; c < C; ++c) {
    double* st = state_.data() + static_cast<std::size_t>(c) * S * 2;
    for (int s = 0; s < S; ++s) {
      const double b0 = sos_(s, 0), b1 = sos_(s, 1), b2 = sos_(s, 2);
      const double a1 = sos_(s, 4), a2 = sos_(s, 5);
      double z0 = st[2 * s], z1 = st[2 * s + 1];
      double* x = data + c;
      for (std::size_t i = 0; i < n; ++i, x += C) {
        const double xi = *x;
        const double y = b0 * xi + z0;
        z0 = b1 * xi - a1 * y + z1;
        z1 = b2 * xi - a2 * y;
        *x = y;
      }
      st[2 * s] = z0;
      st[2 * s + 1] = z1;
    }
  }
}

}  // namespace gaitcast
