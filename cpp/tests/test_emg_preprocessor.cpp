#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "gaitcast/emg_preprocessor.hpp"

using gaitcast::EmgPreprocessor;
using gaitcast::SosMatrix;

namespace {
SosMatrix passthrough() {
  SosMatrix sos(1, 6);
  sos << 1, 0, 0, 1, 0, 0;
  return sos;
}
SosMatrix lowpass() {
  SosMatrix sos(1, 6);
  sos << 0.25, 0.5, 0.25, 1.0, -0.2, 0.05;
  return sos;
}
}  // namespace

TEST(EmgPreprocessor, RectifiesAndZScores) {
  Eigen::VectorXd mean(2), sd(2);
  mean << 1.0, 2.0;
  sd << 2.0, 4.0;
  EmgPreprocessor p(passthrough(), 2, mean, sd);
  std::vector<float> in = {-3.f, 6.f, 1.f, -2.f}, out(4);
  p.process(in.data(), out.data(), 2);
  EXPECT_FLOAT_EQ(out[0], 1.0f);   // (|-3| - 1) / 2
  EXPECT_FLOAT_EQ(out[1], 1.0f);   // (6 - 2) / 4
  EXPECT_FLOAT_EQ(out[2], 0.0f);
  EXPECT_FLOAT_EQ(out[3], 0.0f);
}

TEST(EmgPreprocessor, NonFiniteSamplesNeverReachTheFilterState) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EmgPreprocessor dirty(lowpass(), 2), clean(lowpass(), 2);
  // Channel 0 gets NaN and -inf at samples 3 and 4; the repaired value is the last finite one.
  std::vector<double> a = {1, 5, 2, 5, 3, 5, nan, 5, -inf, 5, 4, 5};
  std::vector<double> b = {1, 5, 2, 5, 3, 5, 3, 5, 3, 5, 4, 5};
  std::vector<double> ya(a.size()), yb(b.size());
  dirty.process(a.data(), ya.data(), 6);
  clean.process(b.data(), yb.data(), 6);
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_TRUE(std::isfinite(ya[i]));
    EXPECT_DOUBLE_EQ(ya[i], yb[i]);
  }
  EXPECT_EQ(dirty.repaired_flags()[0], 1);
  EXPECT_EQ(dirty.repaired_flags()[1], 0);
  EXPECT_EQ(dirty.repaired_counts()[0], 2u);
  dirty.clear_flags();
  EXPECT_EQ(dirty.repaired_flags()[0], 0);
  EXPECT_EQ(dirty.repaired_counts()[0], 2u);
}

TEST(EmgPreprocessor, NonFiniteBeforeAnyFiniteSampleBecomesZero) {
  EmgPreprocessor p(passthrough(), 1);
  double x = std::numeric_limits<double>::quiet_NaN(), y = -1;
  p.process(&x, &y, 1);
  EXPECT_EQ(y, 0.0);
}

TEST(EmgPreprocessor, LongBlocksCrossTheInternalChunkUnchanged) {
  const std::size_t n = EmgPreprocessor::kChunk * 3 + 17;
  std::vector<double> x(n * 3);
  for (std::size_t i = 0; i < x.size(); ++i) x[i] = std::sin(0.37 * i) + 0.1 * (i % 7);
  std::vector<double> one(x.size()), many(x.size());
  EmgPreprocessor p1(lowpass(), 3), p2(lowpass(), 3);
  p1.process(x.data(), one.data(), n);
  for (std::size_t i = 0; i < n; ++i) p2.process(x.data() + 3 * i, many.data() + 3 * i, 1);
  for (std::size_t i = 0; i < x.size(); ++i) ASSERT_DOUBLE_EQ(one[i], many[i]);
}

TEST(EmgPreprocessor, RejectsBadCalibration) {
  Eigen::VectorXd m(2), s(2);
  m << 0, 0;
  s << 1, 0;
  EXPECT_THROW(EmgPreprocessor(passthrough(), 2, m, s), std::invalid_argument);
  Eigen::VectorXd m3(3), s3(3);
  m3.setZero();
  s3.setOnes();
  EXPECT_THROW(EmgPreprocessor(passthrough(), 2, m3, s3), std::invalid_argument);
}
