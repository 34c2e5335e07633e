// A fixed-size latency histogram (log-linear buckets, HDR style): recording never allocates, and
// any percentile is within 1/32 (3 %) of the recorded value. The maximum is kept exactly.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace gaitcast {

class LatencyHistogram {
 public:
  static constexpr int kSubBits = 5;                 // 32 linear sub-buckets per power of two
  static constexpr int kSub = 1 << kSubBits;
  static constexpr int kBuckets = kSub * (64 - kSubBits + 1);

  void record(std::int64_t ns);
  std::uint64_t count() const { return count_; }
  std::int64_t max_ns() const { return max_; }
  std::int64_t min_ns() const { return count_ ? min_ : 0; }
  double mean_ns() const { return count_ ? static_cast<double>(sum_) / static_cast<double>(count_) : 0.0; }
  // q in [0, 1]: the smallest recorded-bucket value v such that >= q of the samples are <= v
  // (the bucket's upper edge, capped at the exact maximum). 0 when empty.
  std::int64_t percentile_ns(double q) const;
  void reset();

  static int bucket_of(std::uint64_t v);
  static std::uint64_t bucket_upper(int b);  // largest value mapping to bucket b

 private:
  std::array<std::uint64_t, kBuckets> counts_{};
  std::uint64_t count_ = 0;
  std::int64_t max_ = 0, min_ = 0;
  std::int64_t sum_ = 0;
};

}  // namespace gaitcast
