// The runtime's building blocks, each against a direct statement of what it must do.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "gaitcast/latency_histogram.hpp"
#include "gaitcast/mask_slice.hpp"
#include "gaitcast/prediction.hpp"
#include "gaitcast/safety.hpp"
#include "gaitcast/sample_quality.hpp"
#include "gaitcast/sha256.hpp"
#include "gaitcast/window_ring.hpp"

using namespace gaitcast;

namespace {
// The cross-part contract's formula, written out literally (float64, then float32).
std::vector<float> contract_slice(const std::vector<double>& mask, int bins, int C, double ps, double pe, int length) {
  double span = std::fmod(std::fmod(pe - ps, 1.0) + 1.0, 1.0);
  if (span < 1e-6) span = 1.0;
  std::vector<float> out(static_cast<std::size_t>(length) * C);  // (length, C)
  for (int i = 0; i < length; ++i) {
    double p = std::fmod(std::fmod(ps + span * i / (length - 1), 1.0) + 1.0, 1.0);
    double x = p * bins - 0.5;
    double k0 = std::floor(x);
    double w = x - k0;
    int k = ((static_cast<int>(k0) % bins) + bins) % bins;
    int k1 = (k + 1) % bins;
    for (int c = 0; c < C; ++c)
      out[static_cast<std::size_t>(i) * C + c] = static_cast<float>((1 - w) * mask[k * C + c] + w * mask[k1 * C + c]);
  }
  return out;
}
}  // namespace

TEST(MaskSlice, HandComputedWholeCycle) {
  // 4 bins, 1 channel: bin centres at 0.125, 0.375, 0.625, 0.875.
  ActivationMask m({1.0, 2.0, 3.0, 4.0}, 4, 1);
  std::vector<float> out(5);
  m.slice_channels_first(0.0, 0.0, 5, out.data());  // equal phases = one whole cycle: p = 0, .25, .5, .75, 0
  EXPECT_FLOAT_EQ(out[0], 2.5f);  // between the last and the first bin (wrap)
  EXPECT_FLOAT_EQ(out[1], 1.5f);
  EXPECT_FLOAT_EQ(out[2], 2.5f);
  EXPECT_FLOAT_EQ(out[3], 3.5f);
  EXPECT_FLOAT_EQ(out[4], 2.5f);
  m.slice_channels_first(0.375, 0.625, 2, out.data());  // exactly on two bin centres
  EXPECT_FLOAT_EQ(out[0], 2.0f);
  EXPECT_FLOAT_EQ(out[1], 3.0f);
}

TEST(MaskSlice, MatchesTheContractFormulaOnRandomPhasesIncludingWraps) {
  std::mt19937 gen(1);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const int bins = 100, C = 8, L = 1200;
  std::vector<double> mask(bins * C);
  for (auto& v : mask) v = u(gen);
  ActivationMask m(mask, bins, C);
  std::vector<float> cl(static_cast<std::size_t>(C) * L);
  int wraps = 0;
  for (int t = 0; t < 200; ++t) {
    const double ps = u(gen), pe = t % 10 == 0 ? ps : u(gen);
    wraps += pe < ps;
    m.slice_channels_first(ps, pe, L, cl.data());
    const auto ref = contract_slice(mask, bins, C, ps, pe, L);
    for (int i = 0; i < L; ++i)
      for (int c = 0; c < C; ++c) ASSERT_EQ(cl[static_cast<std::size_t>(c) * L + i], ref[static_cast<std::size_t>(i) * C + c]);
  }
  EXPECT_GT(wraps, 20);
}

TEST(MaskSlice, RejectsBadMasks) {
  EXPECT_THROW(ActivationMask({1.0, 2.0}, 3, 1), std::invalid_argument);
  EXPECT_THROW(ActivationMask({1.0}, 1, 1), std::invalid_argument);
  EXPECT_THROW(ActivationMask({1.0, std::nan("")}, 2, 1), std::invalid_argument);
}

TEST(ActivationFilter, DividesBySliceRms) {
  std::vector<float> x = {1, -2, 3, 4}, m = {2, 2, 2, 2}, out(4);
  const double rms = activation_filter(x.data(), m.data(), 4, out.data());
  EXPECT_DOUBLE_EQ(rms, 2.0);
  for (int i = 0; i < 4; ++i) EXPECT_FLOAT_EQ(out[i], static_cast<float>(x[i] * 2.0 / (2.0 + 1e-6)));
  std::vector<float> z(4, 0.0f);
  activation_filter(x.data(), z.data(), 4, out.data());  // an all-zero slice stays finite (the 1e-6)
  for (float v : out) EXPECT_EQ(v, 0.0f);
}

TEST(WindowRing, NewestWindowChannelsFirstForAnyChunking) {
  const int C = 3, L = 7;
  WindowRing r(C, L);
  std::vector<float> all;
  std::mt19937 gen(3);
  int t = 0;
  std::vector<float> win(C * L);
  for (int step = 0; step < 50; ++step) {
    const int n = std::uniform_int_distribution<int>(0, 12)(gen);
    std::vector<float> rows;
    for (int i = 0; i < n; ++i, ++t)
      for (int c = 0; c < C; ++c) rows.push_back(static_cast<float>(t * 10 + c));
    r.push(rows.data(), n);
    all.insert(all.end(), rows.begin(), rows.end());
    if (t < L) {
      EXPECT_FALSE(r.full());
      continue;
    }
    ASSERT_TRUE(r.full());
    r.copy_window(win.data());
    for (int c = 0; c < C; ++c)
      for (int i = 0; i < L; ++i) ASSERT_EQ(win[c * L + i], all[(t - L + i) * C + c]) << "t=" << t;
  }
  EXPECT_THROW(WindowRing(0, 5), std::invalid_argument);
}

TEST(Safety, ClampRateLimitHoldAndNonFinite) {
  SafetyLimits lim{0.0, 60.0, 100.0, 5.0};  // 100 deg/s at 50 ms = 5 deg per output
  SafetyFilter s(lim, 0.05);
  std::uint32_t f = 0;
  EXPECT_FLOAT_EQ(s.apply(30.0, false, f), 30.0f);  // the first safe angle is not rate limited
  EXPECT_EQ(f, 0u);
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(50.0, false, f), 35.0f);
  EXPECT_EQ(f, flags::kRateLimited);
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(std::nan(""), false, f), 35.0f);
  EXPECT_EQ(f, flags::kNonFiniteOutput | flags::kHeld);
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(std::numeric_limits<double>::infinity(), false, f), 35.0f);
  EXPECT_TRUE(f & flags::kNonFiniteOutput);
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(10.0, true, f), 35.0f);  // bad input: hold
  EXPECT_EQ(f, flags::kHeld);
  for (int i = 0; i < 20; ++i) {
    f = 0;
    s.apply(1000.0, false, f);
  }
  EXPECT_FLOAT_EQ(static_cast<float>(s.last_safe()), 60.0f);  // clamped, then approached at the rate limit
  EXPECT_TRUE(f & flags::kClamped);
  s.reset();
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(std::nan(""), false, f), 5.0f);  // before any safe angle: the hold angle
  EXPECT_THROW(SafetyFilter(SafetyLimits{10, 0, 1, 0}, 0.05), std::invalid_argument);
  EXPECT_THROW(SafetyFilter(lim, 0.0), std::invalid_argument);
}

TEST(Safety, SeedRateLimitsTheFirstAngleFromTheMeasuredOne) {
  SafetyLimits lim{0.0, 60.0, 100.0, 5.0};  // 5 deg per output
  SafetyFilter s(lim, 0.05);
  s.seed(10.0);  // the joint is at 10 deg; the model says 50
  std::uint32_t f = 0;
  EXPECT_FLOAT_EQ(s.apply(50.0, false, f), 15.0f);
  EXPECT_EQ(f, flags::kRateLimited);
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(50.0, false, f), 20.0f);
  s.seed(80.0);  // a re-enable: the joint moved (beyond the limit: clamped to 60)
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(std::nan(""), false, f), 60.0f);  // held: the joint's own angle
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(30.0, false, f), 55.0f);
  s.seed(40.0);
  s.reset();  // a reset drops a seed not yet used
  f = 0;
  EXPECT_FLOAT_EQ(s.apply(30.0, false, f), 30.0f);
  EXPECT_THROW(s.seed(std::nan("")), std::invalid_argument);
}

TEST(SampleQuality, NonFiniteFlatSaturatedAndCleanRun) {
  QualityConfig q;
  q.fs_hz = 1000;
  q.flat_samples = 5;
  q.saturation_abs = 10.0;
  SampleQuality s(2, q);
  std::vector<float> rows;
  for (int i = 0; i < 20; ++i) rows.insert(rows.end(), {static_cast<float>(i), static_cast<float>(-i)});
  EXPECT_EQ(s.scan(rows.data(), 10), 0u);  // values 0..9 on both channels: clean
  EXPECT_EQ(s.clean_run(), 10u);
  EXPECT_EQ(s.scan(rows.data() + 20, 10), flags::kSaturated);  // |10..19| >= 10
  EXPECT_EQ(s.clean_run(), 0u);
  EXPECT_EQ(s.counts().saturated_samples, 20u);
  s.reset();
  const float nan = std::nanf("");
  std::vector<float> bad = {1, 2, nan, 3, 4, 5};
  EXPECT_EQ(s.scan(bad.data(), 3), flags::kNonFiniteInput);
  EXPECT_EQ(s.clean_run(), 1u);  // the last row is clean again
  EXPECT_EQ(s.counts().nonfinite_samples, 1u);
  EXPECT_EQ(s.channel_bad_counts()[0], 1u);
  s.reset();
  std::vector<float> flat;
  for (int i = 0; i < 8; ++i) flat.insert(flat.end(), {1.5f, static_cast<float>(i)});
  EXPECT_EQ(s.scan(flat.data(), 4), 0u);  // 4 equal samples: not yet flat
  EXPECT_EQ(s.scan(flat.data() + 8, 4), flags::kFlat);  // the 5th makes it flat
  EXPECT_EQ(s.counts().flat_events, 1u);
  EXPECT_EQ(s.clean_run(), 0u);
  EXPECT_EQ(s.take_flags(), flags::kFlat);
  EXPECT_EQ(s.take_flags(), 0u);
}

TEST(SampleQuality, CounterAndTimestampGaps) {
  QualityConfig q;
  q.fs_hz = 100;
  SampleQuality s(1, q);
  std::vector<float> x(10, 1.0f);
  std::uint64_t c = 0;
  EXPECT_EQ(s.continuity(10, &c, nullptr), 0u);
  s.scan(x.data(), 10);
  c = 10;
  EXPECT_EQ(s.continuity(10, &c, nullptr), 0u);
  s.scan(x.data(), 10);
  EXPECT_EQ(s.clean_run(), 20u);
  c = 25;  // 5 samples lost
  EXPECT_EQ(s.continuity(10, &c, nullptr), flags::kGap);
  EXPECT_EQ(s.clean_run(), 0u);
  EXPECT_EQ(s.counts().gaps, 1u);
  EXPECT_EQ(s.counts().missing_samples, 5u);
  double t = 0.0;
  EXPECT_EQ(s.continuity(10, nullptr, &t), 0u);
  t = 0.1;  // exactly 10 samples later
  EXPECT_EQ(s.continuity(10, nullptr, &t), 0u);
  t = 0.25;  // 5 samples late
  EXPECT_EQ(s.continuity(10, nullptr, &t), flags::kGap);
  EXPECT_EQ(s.counts().gaps, 2u);
  EXPECT_EQ(s.counts().missing_samples, 10u);
}

TEST(LatencyHistogram, PercentilesWithinThreePercentAndExactMax) {
  LatencyHistogram h;
  for (int v = 1; v <= 100000; ++v) h.record(v * 10);  // uniform 10 ns .. 1 ms
  EXPECT_EQ(h.count(), 100000u);
  EXPECT_EQ(h.max_ns(), 1000000);
  EXPECT_EQ(h.min_ns(), 10);
  EXPECT_NEAR(static_cast<double>(h.percentile_ns(0.5)), 500000.0, 0.031 * 500000);
  EXPECT_NEAR(static_cast<double>(h.percentile_ns(0.99)), 990000.0, 0.031 * 990000);
  EXPECT_GE(h.percentile_ns(0.99), 990000 - 1);
  EXPECT_EQ(h.percentile_ns(1.0), 1000000);
  for (std::uint64_t v : {0ull, 1ull, 31ull, 32ull, 33ull, 1000ull, 123456789ull, (1ull << 62)}) {
    const int b = LatencyHistogram::bucket_of(v);
    EXPECT_GE(LatencyHistogram::bucket_upper(b), v);
    if (b > 0) {
      EXPECT_LT(LatencyHistogram::bucket_upper(b - 1), v);
    }
  }
  h.reset();
  EXPECT_EQ(h.count(), 0u);
  EXPECT_EQ(h.percentile_ns(0.5), 0);
}

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(sha256_hex("", 0), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc", 3), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string two = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  EXPECT_EQ(sha256_hex(two.data(), two.size()), "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  Sha256 h;  // one million 'a', fed in uneven pieces
  const std::string a(1000, 'a');
  for (int i = 0; i < 1000; ++i) h.update(a.data(), 1000);
  EXPECT_EQ(Sha256::hex(h.digest()), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  EXPECT_THROW(sha256_file_hex("/nonexistent/file"), std::runtime_error);
}
