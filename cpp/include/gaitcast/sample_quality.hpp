// Bad-sample detection on the raw stream, before the filter: non-finite values, flat channels
// (a lost electrode or a stuck ADC), saturated samples, and gaps in the sample counter or the
// timestamps. It feeds the hold policy: a prediction is trusted only when its whole window is clean
// (see clean_run() and docs/bundle.md, "Bad samples").
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace gaitcast {

struct QualityConfig {
  double fs_hz = 0;
  int flat_samples = 0;          // a channel unchanged (|dx| <= flat_eps) this many samples is flat; 0 = off
  double flat_eps = 0.0;
  double saturation_abs = 0.0;   // |x| >= this is saturated; 0 = off (the ADC's range is not known)
  double gap_tolerance = 0.5;    // timestamp gap flagged when t - t_expected > tolerance / fs
};

struct QualityCounts {
  std::uint64_t nonfinite_samples = 0;  // values (sample x channel)
  std::uint64_t flat_events = 0;        // a channel entering the flat state
  std::uint64_t saturated_samples = 0;  // values
  std::uint64_t gaps = 0;               // discontinuities (counter or timestamp)
  std::uint64_t missing_samples = 0;    // samples lost in counter gaps (or estimated from timestamps)
};

class SampleQuality {
 public:
  SampleQuality(int channels, const QualityConfig& cfg);

  // Stream continuity of a block of n samples from its first sample's metadata: its counter
  // (consecutive integers) and/or timestamp in seconds (either may be null). Returns kGap or 0.
  std::uint32_t continuity(std::size_t n, const std::uint64_t* first_counter, const double* first_time_s);
  // Scans n raw samples (row-major n x C) for non-finite, flat and saturated values.
  std::uint32_t scan(const float* rows, std::size_t n);
  // Flags of the samples scanned since the last take_flags(); clears them.
  std::uint32_t take_flags() {
    std::uint32_t f = pending_;
    pending_ = 0;
    return f;
  }
  // Consecutive clean samples up to the newest one (a gap or a bad sample resets it to 0).
  std::uint64_t clean_run() const { return clean_run_; }
  const QualityCounts& counts() const { return counts_; }
  // Per channel: values flagged non-finite / flat / saturated, since construction or reset.
  const std::vector<std::uint64_t>& channel_bad_counts() const { return channel_bad_; }
  void reset();

 private:
  int channels_;
  QualityConfig cfg_;
  std::vector<float> last_;
  std::vector<int> same_run_;
  std::vector<std::uint8_t> is_flat_;
  std::vector<std::uint64_t> channel_bad_;
  bool have_last_ = false;
  bool have_meta_counter_ = false, have_meta_time_ = false;
  std::uint64_t next_counter_ = 0;
  double next_time_ = 0;
  std::uint64_t clean_run_ = 0;
  std::uint32_t pending_ = 0;
  QualityCounts counts_;
};

}  // namespace gaitcast
