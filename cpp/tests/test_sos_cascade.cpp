#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "gaitcast/sos_cascade.hpp"

using gaitcast::SosCascade;
using gaitcast::SosMatrix;

namespace {
SosMatrix two_sections() {
  SosMatrix sos(2, 6);
  sos << 0.2, 0.4, 0.2, 1.0, -0.3, 0.1,  //
      1.0, -2.0, 1.0, 2.0, -1.6, 0.7;    // a0 = 2: normalised by the constructor
  return sos;
}

// Direct form I reference, one channel, one section at a time.
std::vector<double> reference(const SosMatrix& sos_in, std::vector<double> x) {
  for (int s = 0; s < sos_in.rows(); ++s) {
    auto r = sos_in.row(s) / sos_in(s, 3);
    std::vector<double> y(x.size());
    double x1 = 0, x2 = 0, y1 = 0, y2 = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      y[i] = r(0) * x[i] + r(1) * x1 + r(2) * x2 - r(4) * y1 - r(5) * y2;
      x2 = x1; x1 = x[i]; y2 = y1; y1 = y[i];
    }
    x = y;
  }
  return x;
}
}  // namespace

TEST(SosCascade, MatchesDirectFormReferencePerChannel) {
  const int C = 3, N = 500;
  std::mt19937 rng(1);
  std::normal_distribution<double> nd;
  std::vector<double> data(N * C);
  for (auto& v : data) v = nd(rng);
  std::vector<double> orig = data;
  SosCascade f(two_sections(), C);
  f.process_inplace(data.data(), N);
  for (int c = 0; c < C; ++c) {
    std::vector<double> x(N);
    for (int i = 0; i < N; ++i) x[i] = orig[i * C + c];
    auto y = reference(two_sections(), x);
    for (int i = 0; i < N; ++i) ASSERT_NEAR(data[i * C + c], y[i], 1e-12 * (1 + std::abs(y[i])));
  }
}

TEST(SosCascade, AnyBlockSplitGivesTheSameOutput) {
  const int C = 2, N = 777;
  std::mt19937 rng(2);
  std::normal_distribution<double> nd;
  std::vector<double> a(N * C);
  for (auto& v : a) v = nd(rng);
  std::vector<double> b = a;
  SosCascade f1(two_sections(), C), f2(two_sections(), C);
  f1.process_inplace(a.data(), N);
  std::uniform_int_distribution<int> len(0, 70);
  for (int done = 0; done < N;) {
    int m = std::min(len(rng), N - done);
    f2.process_inplace(b.data() + done * C, m);
    done += m;
  }
  for (int i = 0; i < N * C; ++i) ASSERT_DOUBLE_EQ(a[i], b[i]);
}

TEST(SosCascade, ResetClearsState) {
  SosCascade f(two_sections(), 1);
  std::vector<double> x(50, 1.0), y = x;
  f.process_inplace(x.data(), 50);
  f.reset();
  f.process_inplace(y.data(), 50);
  SosCascade g(two_sections(), 1);
  std::vector<double> z(50, 1.0);
  g.process_inplace(z.data(), 50);
  for (int i = 0; i < 50; ++i) EXPECT_DOUBLE_EQ(y[i], z[i]);
}

TEST(SosCascade, RejectsBadCoefficients) {
  SosMatrix sos(1, 6);
  sos << 1, 0, 0, 0, 0, 0;
  EXPECT_THROW(SosCascade(sos, 1), std::invalid_argument);
  sos << 1, 0, 0, 1, 0, 0;
  EXPECT_THROW(SosCascade(sos, 0), std::invalid_argument);
}
