// Every kernel path this CPU can run (generic loops, portable, AVX2, AVX-512) against the plain
// scalar reference (reference.hpp), on the Table I shapes (the vectorised kernels) and on others.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "gaitcast/train_kernels.hpp"
#include "reference.hpp"

namespace tk = gaitcast::train_kernels;
namespace ref = gaitcast::train_kernels::reference;
using tk::Path;

namespace {

std::vector<float> randn(std::size_t n, unsigned seed, float scale = 1.0f, float offset = 0.0f) {
  std::mt19937 gen(seed);
  std::normal_distribution<float> d(0.0f, 1.0f);
  std::vector<float> v(n);
  for (auto& x : v) x = d(gen) * scale + offset;
  return v;
}
ref::Vec to_d(const std::vector<float>& v) { return ref::Vec(v.begin(), v.end()); }

// |a - r| <= tol * max|r| everywhere (float32 paths vs the double reference).
void expect_close(const std::vector<float>& a, const ref::Vec& r, double tol, const char* what) {
  ASSERT_EQ(a.size(), r.size()) << what;
  double scale = 0;
  for (double v : r) scale = std::max(scale, std::abs(v));
  double worst = 0;
  std::size_t at = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const double e = std::abs(double(a[i]) - r[i]);
    if (!(e <= worst)) worst = e, at = i;
  }
  EXPECT_LE(worst, tol * scale) << what << ": worst error at " << at << " (" << a[at] << " vs " << r[at] << ")";
}

class Paths : public ::testing::TestWithParam<Path> {
 protected:
  void SetUp() override {
    if (!tk::path_supported(GetParam()))
      GTEST_SKIP() << "this CPU (" << tk::cpu_model() << ") cannot run the " << tk::path_name(GetParam()) << " path";
  }
  Path path() const { return GetParam(); }
};

struct ConvCase {
  int fi, k;
  long t;
  bool slope;
};

void check_conv_pool(Path path, const ConvCase& c) {
  const long N = 7, T = c.t;
  const int Fi = c.fi, Fo = 16, K = c.k, P = 5;
  const long J = (T - K + 1) / P;
  const auto x = randn(N * T * Fi, 1 + Fi), w = randn(Fo * Fi * K, 2, 0.3f), b = randn(Fo, 3);
  const auto g = randn(N * J * Fo, 4);
  const float sl = 0.2f;
  const tk::ConvPoolShape s = tk::conv_pool_shape(N, T, J, Fi, Fo, K, P);
  std::vector<float> out(N * J * Fo), dx(N * T * Fi, -1.0f), dw(Fo * Fi * K), db(Fo);
  std::vector<std::uint8_t> arg(N * J * Fo);
  tk::conv_pool_forward(x.data(), w.data(), b.data(), out.data(), arg.data(), s, c.slope, sl, path);
  const auto r = ref::conv_pool_forward(to_d(x), to_d(w), to_d(b), N, T, J, Fi, Fo, K, P, c.slope, sl);
  expect_close(out, r.out, 1e-5, "out");
  long differ = 0;
  for (std::size_t i = 0; i < arg.size(); ++i)
    if (arg[i] != r.phase[i]) {
      ++differ;
      EXPECT_LT(r.top2[i], 1e-4) << "phase " << i << " differs from the reference's clear maximum";
    }
  EXPECT_LE(differ, 2);
  // backward through the kernel's own phases, so a near-tie cannot move the comparison
  std::vector<int> phase(arg.begin(), arg.end());
  tk::conv_pool_backward(x.data(), w.data(), out.data(), arg.data(), g.data(), dx.data(), dw.data(), db.data(), s,
                         c.slope, sl, path);
  const auto rg = ref::conv_pool_backward(to_d(x), to_d(w), to_d(out), phase, to_d(g), N, T, J, Fi, Fo, K, P,
                                          c.slope, sl);
  expect_close(dx, rg.dx, 1e-5, "dx");
  expect_close(dw, rg.dw, 1e-5, "dw");
  expect_close(db, rg.db, 1e-5, "db");
  // no input gradient wanted: the weight gradients stay the same
  std::vector<float> dw2(dw.size()), db2(db.size());
  tk::conv_pool_backward(x.data(), w.data(), out.data(), arg.data(), g.data(), nullptr, dw2.data(), db2.data(), s,
                         c.slope, sl, path);
  EXPECT_EQ(dw, dw2);
  EXPECT_EQ(db, db2);
}

}  // namespace

TEST_P(Paths, ConvPoolTableILayersMatchReference) {
  // conv 1 (6 taps on 1 feature, 1200 samples) and conv 2 (5 taps on 16 features, 239 and 60 samples:
  // an odd number of pooled outputs, so the pairwise blocks have a tail)
  for (const ConvCase& c : {ConvCase{1, 6, 1200, true}, ConvCase{16, 5, 239, true}, ConvCase{16, 5, 60, false},
                            ConvCase{1, 6, 33, false}}) {
    SCOPED_TRACE("fi " + std::to_string(c.fi) + " T " + std::to_string(c.t));
    check_conv_pool(path(), c);
  }
}

TEST_P(Paths, ConvPoolOtherShapesRunTheGenericLoopsExactly) {
  // 3 -> 4 features, kernel 2, pool 3, a ragged tail: no vectorised kernel, double precision
  const long N = 3, T = 50, J = 16;
  const int Fi = 3, Fo = 4, K = 2, P = 3;
  const auto xf = randn(N * T * Fi, 5), wf = randn(Fo * Fi * K, 6), bf = randn(Fo, 7), gf = randn(N * J * Fo, 8);
  const ref::Vec x = to_d(xf), w = to_d(wf), b = to_d(bf), g = to_d(gf);
  const tk::ConvPoolShape s = tk::conv_pool_shape(N, T, J, Fi, Fo, K, P);
  ref::Vec out(N * J * Fo), dx(N * T * Fi, -1), dw(Fo * Fi * K), db(Fo);
  std::vector<std::uint8_t> arg(N * J * Fo);
  tk::conv_pool_forward(x.data(), w.data(), b.data(), out.data(), arg.data(), s, false, 0.0, path());
  const auto r = ref::conv_pool_forward(x, w, b, N, T, J, Fi, Fo, K, P, false, 0);
  for (std::size_t i = 0; i < out.size(); ++i) {
    EXPECT_NEAR(out[i], r.out[i], 1e-12);
    EXPECT_EQ(arg[i], r.phase[i]);
  }
  tk::conv_pool_backward(x.data(), w.data(), out.data(), arg.data(), g.data(), dx.data(), dw.data(), db.data(), s,
                         false, 0.0, path());
  const auto rg = ref::conv_pool_backward(x, w, out, r.phase, g, N, T, J, Fi, Fo, K, P, false, 0);
  for (std::size_t i = 0; i < dx.size(); ++i) EXPECT_NEAR(dx[i], rg.dx[i], 1e-12);
  for (long t = 49; t < T; ++t) EXPECT_EQ(dx[t * Fi], 0.0) << "no window reaches sample " << t;
  for (std::size_t i = 0; i < dw.size(); ++i) EXPECT_NEAR(dw[i], rg.dw[i], 1e-12);
  for (std::size_t i = 0; i < db.size(); ++i) EXPECT_NEAR(db[i], rg.db[i], 1e-12);
}

TEST_P(Paths, ConvPoolPropagatesNaNAndIsDeterministic) {
  const long N = 2, T = 10;
  std::vector<float> x(N * T, 0.0f), w(16 * 6, 1.0f), b(16, 0.0f), out(N * 16), out2(N * 16);
  std::vector<std::uint8_t> arg(N * 16), arg2(N * 16);
  x[3] = NAN;
  const auto s = tk::conv_pool_shape(N, T, 1, 1, 16, 6, 5);
  tk::conv_pool_forward(x.data(), w.data(), b.data(), out.data(), arg.data(), s, true, 0.2f, path());
  for (int o = 0; o < 16; ++o) {
    EXPECT_TRUE(std::isnan(out[o])) << "filter " << o;
    EXPECT_EQ(out[16 + o], 0.0f);
  }
  const auto xr = randn(9 * 239 * 16, 9), wr = randn(16 * 16 * 5, 10);
  std::vector<float> o1(9 * 47 * 16), o2(9 * 47 * 16);
  std::vector<std::uint8_t> a1(o1.size()), a2(o1.size());
  const auto s2 = tk::conv_pool_shape(9, 239, 47, 16, 16, 5, 5);
  tk::conv_pool_forward(xr.data(), wr.data(), b.data(), o1.data(), a1.data(), s2, true, 0.2f, path());
  tk::conv_pool_forward(xr.data(), wr.data(), b.data(), o2.data(), a2.data(), s2, true, 0.2f, path());
  EXPECT_EQ(o1, o2);
  EXPECT_EQ(a1, a2);
}

TEST_P(Paths, BatchNormMatchesReference) {
  for (int C : {16, 3}) {
    SCOPED_TRACE("channels " + std::to_string(C));
    const long R = 6 * 239;
    const auto x = randn(R * C, 11, 2.0f, 3.0f), g = randn(R * C, 12);  // offset: cancellation-prone
    std::vector<float> gamma(C), beta(C), y(R * C), dx(R * C), dgamma(C), dbeta(C);
    for (int c = 0; c < C; ++c) gamma[c] = 0.5f + 0.06f * c, beta[c] = 0.1f * c - 0.5f;
    std::vector<double> mean(C), invstd(C);
    tk::batch_norm_forward(x.data(), gamma.data(), beta.data(), y.data(), mean.data(), invstd.data(), R, C, 1e-5,
                           path());
    const auto r = ref::batch_norm_forward(to_d(x), to_d(gamma), to_d(beta), R, C, 1e-5);
    expect_close(y, r.y, 1e-5, "y");
    for (int c = 0; c < C; ++c) {  // float32 kernels: the rows' offsets are taken in float
      EXPECT_NEAR(mean[c], r.mean[c], 1e-7 * std::abs(r.mean[c]));
      EXPECT_NEAR(invstd[c], r.invstd[c], 1e-6 * r.invstd[c]);
    }
    tk::batch_norm_backward(x.data(), g.data(), gamma.data(), mean.data(), invstd.data(), dx.data(), dgamma.data(),
                            dbeta.data(), R, C, path());
    const auto rg = ref::batch_norm_backward(to_d(x), to_d(g), to_d(gamma), r.mean, r.invstd, R, C);
    expect_close(dx, rg.dx, 1e-5, "dx");
    expect_close(dgamma, rg.dgamma, 1e-5, "dgamma");
    expect_close(dbeta, rg.dbeta, 1e-5, "dbeta");
  }
}

TEST_P(Paths, BatchNormStatisticsSurviveAFarOffset) {
  const long R = 50000;
  const auto x = randn(R * 16, 13, 0.01f, 100.0f);  // mean >> std: float sums would cancel
  std::vector<float> gamma(16, 1.0f), beta(16, 0.0f), y(R * 16);
  std::vector<double> mean(16), invstd(16);
  tk::batch_norm_forward(x.data(), gamma.data(), beta.data(), y.data(), mean.data(), invstd.data(), R, 16, 1e-5,
                         path());
  const auto r = ref::batch_norm_forward(to_d(x), to_d(gamma), to_d(beta), R, 16, 1e-5);
  for (int c = 0; c < 16; ++c) {
    EXPECT_NEAR(mean[c], r.mean[c], 1e-12 * 100);
    EXPECT_NEAR(invstd[c], r.invstd[c], 1e-6 * r.invstd[c]);
  }
}

TEST_P(Paths, UpConvMatchesReference) {
  struct Case {
    int fo, m;
    long j;
    bool slope;
  };
  // the decoder's two layers (16 -> 16 with 9 box taps, 16 -> 1 with 10), short rows too, and a
  // shape with no vectorised kernel
  for (const Case& c : {Case{16, 9, 47, true}, Case{1, 10, 239, false}, Case{16, 9, 3, false}, Case{1, 10, 1, true},
                        Case{3, 7, 9, true}}) {
    SCOPED_TRACE("fo " + std::to_string(c.fo) + " J " + std::to_string(c.j));
    const long N = 5, J = c.j;
    const int Fi = 16, Fo = c.fo, M = c.m, S = 5;
    const auto s = tk::up_conv_shape(N, J, Fi, Fo, M, S);
    const auto z = randn(N * J * Fi, 14), box = randn(Fi * Fo * M, 15, 0.3f), b = randn(Fo, 16);
    const auto g = randn(N * s.l * Fo, 17);
    std::vector<float> out(N * s.l * Fo), dz(N * J * Fi), dbox(Fi * Fo * M), db(Fo);
    tk::up_conv_forward(z.data(), box.data(), b.data(), out.data(), s, c.slope, 0.2f, path());
    const auto r = ref::up_conv_forward(to_d(z), to_d(box), to_d(b), N, J, Fi, Fo, M, S, c.slope, 0.2);
    expect_close(out, r, 1e-5, "out");
    tk::up_conv_backward(z.data(), box.data(), out.data(), g.data(), dz.data(), dbox.data(), db.data(), s, c.slope,
                         0.2f, path());
    const auto rg = ref::up_conv_backward(to_d(z), to_d(box), to_d(out), to_d(g), N, J, Fi, Fo, M, S, c.slope, 0.2);
    expect_close(dz, rg.dz, 1e-5, "dz");
    expect_close(dbox, rg.dbox, 1e-5, "dbox");
    expect_close(db, rg.db, 1e-5, "db");
  }
}

INSTANTIATE_TEST_SUITE_P(AllPaths, Paths, ::testing::Values(Path::generic, Path::portable, Path::avx2, Path::avx512),
                         [](const ::testing::TestParamInfo<Path>& i) { return std::string(tk::path_name(i.param)); });

TEST(Dispatch, AutoPicksTheFastestSupportedPathAndNamesRoundTrip) {
  const auto paths = tk::supported_paths();
  ASSERT_FALSE(paths.empty());
  EXPECT_EQ(paths.back(), Path::portable);
  EXPECT_EQ(tk::path_from_env(nullptr), paths.front());
  EXPECT_EQ(tk::path_from_env(""), paths.front());
  EXPECT_EQ(tk::path_from_env("auto"), paths.front());
  for (Path p : paths) EXPECT_EQ(tk::path_from_env(tk::path_name(p)), p);
  for (Path p : {Path::generic, Path::portable, Path::avx2, Path::avx512})
    EXPECT_EQ(tk::path_from_name(tk::path_name(p)), p);
#if defined(__x86_64__)
  EXPECT_EQ(tk::path_supported(Path::avx2), __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"));
#else
  EXPECT_FALSE(tk::path_supported(Path::avx2));
#endif
}

TEST(Dispatch, ForcingAPathThisCpuCannotRunIsAClearError) {
  EXPECT_THROW(tk::path_from_env("avx3"), std::invalid_argument);
  EXPECT_THROW(tk::path_from_env("generic"), std::invalid_argument);
  for (Path p : {Path::avx2, Path::avx512}) {
    if (tk::path_supported(p)) continue;
    try {
      tk::path_from_env(tk::path_name(p));
      ADD_FAILURE() << "forcing " << tk::path_name(p) << " on a CPU without it did not fail";
    } catch (const std::runtime_error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("cannot run on this CPU"), std::string::npos) << m;
      EXPECT_NE(m.find("lacks"), std::string::npos) << m;
      EXPECT_NE(m.find("portable"), std::string::npos) << m;  // what it can run instead
    }
    // and calling a kernel on it directly is refused, never executed
    std::vector<float> x(10), w(16 * 6), b(16), out(16);
    std::vector<std::uint8_t> arg(16);
    EXPECT_THROW(tk::conv_pool_forward(x.data(), w.data(), b.data(), out.data(), arg.data(),
                                       tk::conv_pool_shape(1, 10, 1, 1, 16, 6, 5), false, 0.0f, p),
                 std::runtime_error);
  }
}

TEST(Dispatch, ShapeChecksNameTheLimit) {
  EXPECT_THROW(tk::conv_pool_shape(1, 10, 2, 1, 16, 6, 5), std::invalid_argument);  // needs 11 samples
  EXPECT_THROW(tk::conv_pool_shape(1, 100, 1, 1, 16, 40, 5), std::invalid_argument);
  EXPECT_THROW(tk::up_conv_shape(1, 0, 16, 16, 9, 5), std::invalid_argument);
  EXPECT_THROW(tk::up_conv_shape(1, 4, 16, 16, 3, 5), std::invalid_argument);
  std::vector<float> x(16), y(16);
  std::vector<double> m(16), s(16);
  EXPECT_THROW(tk::batch_norm_forward(x.data(), x.data(), x.data(), y.data(), m.data(), s.data(), 0, 16, 1e-5,
                                      Path::generic),
               std::invalid_argument);
}
