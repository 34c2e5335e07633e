#include "gaitcast/emg_preprocessor.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gaitcast {

EmgPreprocessor::EmgPreprocessor(const SosMatrix& sos, int channels, const Eigen::VectorXd& mean,
                                 const Eigen::VectorXd& std)
    : cascade_(sos, channels), channels_(channels) {
  scratch_.assign(kChunk * static_cast<std::size_t>(channels), 0.0);
  last_finite_.assign(channels, 0.0);
  flags_.assign(channels, 0);
  counts_.assign(channels, 0);
  if (mean.size() || std.size()) set_calibration(mean, std);
}

void EmgPreprocessor::set_calibration(const Eigen::VectorXd& mean, const Eigen::VectorXd& std) {
  if (mean.size() != channels_ || std.size() != channels_)
    throw std::invalid_argument("EmgPreprocessor: calibration needs " + std::to_string(channels_) +
                                " means and stds, got " + std::to_string(mean.size()) + " and " +
                                std::to_string(std.size()));
  for (int c = 0; c < channels_; ++c) {
    if (!std::isfinite(mean[c]) || !std::isfinite(std[c]) || !(std[c] > 0.0))
      throw std::invalid_argument("EmgPreprocessor: channel " + std::to_string(c) +
                                  " calibration must be finite with std > 0");
  }
  mean_ = mean;
  std_ = std;
  inv_std_ = std.cwiseInverse();
}

void EmgPreprocessor::reset() {
  cascade_.reset();
  std::fill(last_finite_.begin(), last_finite_.end(), 0.0);
  clear_flags();
  std::fill(counts_.begin(), counts_.end(), 0);
}

void EmgPreprocessor::clear_flags() { std::fill(flags_.begin(), flags_.end(), 0); }

void EmgPreprocessor::process(const float* in, float* out, std::size_t n) { run(in, out, n); }
void EmgPreprocessor::process(const double* in, double* out, std::size_t n) { run(in, out, n); }

template <typename T>
void EmgPreprocessor::run(const T* in, T* out, std::size_t n) {
  const std::size_t C = static_cast<std::size_t>(channels_);
  const bool zscore = has_calibration();
  for (std::size_t done = 0; done < n;) {
    const std::size_t m = std::min(kChunk, n - done);
    const T* src = in + done * C;
    // Repair: a non-finite sample repeats the channel's last finite raw value (0 before any), so
    // it never enters the filter state.
    for (std::size_t i = 0; i < m; ++i) {
      for (std::size_t c = 0; c < C; ++c) {
        double v = static_cast<double>(src[i * C + c]);
        if (std::isfinite(v)) {
          last_finite_[c] = v;
        } else {
          v = last_finite_[c];
          flags_[c] = 1;
          ++counts_[c];
        }
        scratch_[i * C + c] = v;
      }
    }
    cascade_.process_inplace(scratch_.data(), m);
    T* dst = out + done * C;
    for (std::size_t i = 0; i < m; ++i) {
      for (std::size_t c = 0; c < C; ++c) {
        double y = std::abs(scratch_[i * C + c]);
        if (zscore) y = (y - mean_[c]) * inv_std_[c];
        dst[i * C + c] = static_cast<T>(y);
      }
    }
    done += m;
  }
}

}  // namespace gaitcast
