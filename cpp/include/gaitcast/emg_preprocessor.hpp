// The causal sEMG preprocessing chain, identical offline (training data) and online (50 ms loop):
//   non-finite repair -> band-pass + notch (one SOS cascade) -> full-wave rectification -> z-score.
// Linear filtering comes before the rectifier (a non-linearity would fold mains and motion
// artefact into the band); z-scoring comes last so its statistics describe what the model sees.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "gaitcast/sos_cascade.hpp"

namespace gaitcast {

class EmgPreprocessor {
 public:
  // mean/std: per-channel statistics of the rectified calibration signal; empty = no z-score.
  EmgPreprocessor(const SosMatrix& sos, int channels, const Eigen::VectorXd& mean = {},
                  const Eigen::VectorXd& std = {});

  int channels() const { return channels_; }
  void set_calibration(const Eigen::VectorXd& mean, const Eigen::VectorXd& std);
  bool has_calibration() const { return mean_.size() == channels_; }
  const Eigen::VectorXd& mean() const { return mean_; }
  const Eigen::VectorXd& stddev() const { return std_; }

  // Row-major n x C in, n x C out (may alias). Never allocates.
  void process(const float* in, float* out, std::size_t n);
  void process(const double* in, double* out, std::size_t n);

  // Clears filter state, repair memory, flags and counters.
  void reset();

  // A channel's flag is set when one of its samples was non-finite since the last clear_flags().
  const std::vector<std::uint8_t>& repaired_flags() const { return flags_; }
  const std::vector<std::uint64_t>& repaired_counts() const { return counts_; }
  void clear_flags();

  static constexpr std::size_t kChunk = 256;  // samples per internal pass (fixed scratch)

 private:
  template <typename T>
  void run(const T* in, T* out, std::size_t n);

  SosCascade cascade_;
  int channels_;
  Eigen::VectorXd mean_, std_, inv_std_;
  std::vector<double> scratch_;
  std::vector<double> last_finite_;
  std::vector<std::uint8_t> flags_;
  std::vector<std::uint64_t> counts_;
};

}  // namespace gaitcast
