#include "gaitcast/latency_histogram.hpp"

#include <algorithm>
#include <cmath>

namespace gaitcast {

int LatencyHistogram::bucket_of(std::uint64_t v) {
  if (v < static_cast<std::uint64_t>(kSub)) return static_cast<int>(v);
  const int msb = 63 - __builtin_clzll(v);  // >= kSubBits
  const int shift = msb - kSubBits;         // v >> shift is in [kSub, 2 kSub)
  return kSub * (shift + 1) + static_cast<int>((v >> shift) - kSub);
}

std::uint64_t LatencyHistogram::bucket_upper(int b) {
  if (b < kSub) return static_cast<std::uint64_t>(b);
  const int shift = b / kSub - 1;
  const std::uint64_t lo = (static_cast<std::uint64_t>(kSub + b % kSub)) << shift;
  return lo + ((std::uint64_t{1} << shift) - 1);
}

void LatencyHistogram::record(std::int64_t ns) {
  if (ns < 0) ns = 0;
  ++counts_[bucket_of(static_cast<std::uint64_t>(ns))];
  if (count_ == 0 || ns < min_) min_ = ns;
  if (ns > max_) max_ = ns;
  ++count_;
  sum_ += ns;
}

std::int64_t LatencyHistogram::percentile_ns(double q) const {
  if (count_ == 0) return 0;
  q = std::clamp(q, 0.0, 1.0);
  const std::uint64_t rank = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count_))));
  std::uint64_t seen = 0;
  for (int b = 0; b < kBuckets; ++b) {
    seen += counts_[b];
    if (seen >= rank) return std::min<std::int64_t>(static_cast<std::int64_t>(bucket_upper(b)), max_);
  }
  return max_;
}

void LatencyHistogram::reset() { *this = LatencyHistogram(); }

}  // namespace gaitcast
