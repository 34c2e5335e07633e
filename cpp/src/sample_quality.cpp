#include "gaitcast/sample_quality.hpp"

#include <cmath>
#include <stdexcept>
#include <string>

#include "gaitcast/prediction.hpp"

namespace gaitcast {

SampleQuality::SampleQuality(int channels, const QualityConfig& cfg)
    : channels_(channels), cfg_(cfg), last_(channels > 0 ? channels : 0, 0.0f),
      same_run_(last_.size(), 0), is_flat_(last_.size(), 0), channel_bad_(last_.size(), 0) {
  if (channels < 1) throw std::invalid_argument("sample quality: channels must be >= 1");
  if (!(cfg.fs_hz > 0)) throw std::invalid_argument("sample quality: fs_hz must be > 0");
  if (cfg.flat_samples < 0 || cfg.flat_eps < 0 || cfg.saturation_abs < 0 || !(cfg.gap_tolerance > 0))
    throw std::invalid_argument("sample quality: flat_samples, flat_eps and saturation_abs must be >= 0 "
                                "and gap_tolerance > 0");
}

void SampleQuality::reset() {
  std::fill(last_.begin(), last_.end(), 0.0f);
  std::fill(same_run_.begin(), same_run_.end(), 0);
  std::fill(is_flat_.begin(), is_flat_.end(), 0);
  std::fill(channel_bad_.begin(), channel_bad_.end(), 0);
  have_last_ = have_meta_counter_ = have_meta_time_ = false;
  clean_run_ = 0;
  pending_ = 0;
  counts_ = {};
}

std::uint32_t SampleQuality::continuity(std::size_t n, const std::uint64_t* first_counter,
                                        const double* first_time_s) {
  std::uint32_t seen = 0;
  // Stream continuity: the block must start where the previous one ended.
  if (first_counter) {
    if (have_meta_counter_ && *first_counter != next_counter_) {
      ++counts_.gaps;
      // A counter that went backwards is a discontinuity too; only a forward jump counts as missing.
      if (*first_counter > next_counter_) counts_.missing_samples += *first_counter - next_counter_;
      seen |= flags::kGap;
    }
    next_counter_ = *first_counter + n;
    have_meta_counter_ = true;
  }
  if (first_time_s) {
    const double period = 1.0 / cfg_.fs_hz;
    if (have_meta_time_) {
      const double late = *first_time_s - next_time_;
      if (late > cfg_.gap_tolerance * period || late < -cfg_.gap_tolerance * period) {
        if (!(seen & flags::kGap)) {
          ++counts_.gaps;
          if (late > 0 && !first_counter) counts_.missing_samples += static_cast<std::uint64_t>(std::llround(late / period));
        }
        seen |= flags::kGap;
      }
    }
    next_time_ = *first_time_s + static_cast<double>(n) * period;
    have_meta_time_ = true;
  }
  if (seen & flags::kGap) clean_run_ = 0;
  pending_ |= seen;
  return seen;
}

std::uint32_t SampleQuality::scan(const float* rows, std::size_t n) {
  std::uint32_t seen = 0;
  for (std::size_t r = 0; r < n; ++r) {
    const float* row = rows + r * channels_;
    bool bad = false;
    for (int c = 0; c < channels_; ++c) {
      const float x = row[c];
      bool ch_bad = false;
      if (!std::isfinite(x)) {
        ++counts_.nonfinite_samples;
        seen |= flags::kNonFiniteInput;
        ch_bad = true;
        same_run_[c] = 0;  // the repaired value is not a real sample: it ends a flat run
        is_flat_[c] = 0;
      } else {
        if (cfg_.saturation_abs > 0 && std::fabs(x) >= cfg_.saturation_abs) {
          ++counts_.saturated_samples;
          seen |= flags::kSaturated;
          ch_bad = true;
        }
        if (cfg_.flat_samples > 0) {
          if (have_last_ && std::fabs(static_cast<double>(x) - last_[c]) <= cfg_.flat_eps) {
            if (++same_run_[c] + 1 >= cfg_.flat_samples) {
              if (!is_flat_[c]) ++counts_.flat_events;
              is_flat_[c] = 1;
            }
          } else {
            same_run_[c] = 0;
            is_flat_[c] = 0;
          }
          if (is_flat_[c]) {
            seen |= flags::kFlat;
            ch_bad = true;
          }
        }
        last_[c] = x;
      }
      if (ch_bad) ++channel_bad_[c];
      bad = bad || ch_bad;
    }
    have_last_ = true;
    clean_run_ = bad ? 0 : clean_run_ + 1;
  }
  pending_ |= seen;
  return seen;
}

}  // namespace gaitcast
