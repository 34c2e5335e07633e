// Times each training kernel on the Table I shapes of one training step (batch 512, 8 electrodes)
// on every path this CPU can run, the generic loops included as the same-run reference. Thread CPU
// time, so load from other processes inflates it less than wall time (caches are still shared).
//   bench_train_kernels [batch] [reps]       (prints the median ms per call)
#include <algorithm>
#include <ctime>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "gaitcast/train_kernels.hpp"

namespace tk = gaitcast::train_kernels;

namespace {
std::vector<float> randn(std::size_t n, unsigned seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<float> d(0.0f, 1.0f);
  std::vector<float> v(n);
  for (auto& x : v) x = d(gen);
  return v;
}
// Thread CPU time, not wall time: the machine may be shared, and the kernels are single-threaded.
double cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}
double median_ms(const std::function<void()>& f, int reps) {
  std::vector<double> t;
  f();  // warm-up: page faults, caches
  for (int r = 0; r < reps; ++r) {
    const double a = cpu_ms();
    f();
    t.push_back(cpu_ms() - a);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}
}  // namespace

int main(int argc, char** argv) {
  const long B = argc > 1 ? std::atol(argv[1]) : 512, N = B * 8;
  const int reps = argc > 2 ? std::atoi(argv[2]) : 5;
  const float sl = 0.2f;
  const auto s1 = tk::conv_pool_shape(N, 1200, 239, 1, 16, 6, 5);
  const auto s2 = tk::conv_pool_shape(N, 239, 47, 16, 16, 5, 5);
  const auto u1 = tk::up_conv_shape(N, 47, 16, 16, 9, 5);
  const auto u2 = tk::up_conv_shape(N, 239, 16, 1, 10, 5);
  const long R = N * 239;
  auto x1 = randn(N * 1200, 1), w1 = randn(16 * 6, 2), b = randn(16, 3), x2 = randn(N * 239 * 16, 4);
  auto w2 = randn(16 * 16 * 5, 5), g1 = randn(N * 239 * 16, 6), g2 = randn(N * 47 * 16, 7);
  auto box1 = randn(16 * 16 * 9, 8), box2 = randn(16 * 10, 9), gu2 = randn(N * 1200, 10);
  std::vector<float> o1(N * 239 * 16), o2(N * 47 * 16), dx1(N * 1200), dx2(N * 239 * 16), dw(16 * 16 * 9), db(16);
  std::vector<std::uint8_t> a1(o1.size()), a2(o2.size());
  std::vector<float> uo1(N * 239 * 16), uo2(N * 1200), dz1(N * 47 * 16), dz2(N * 239 * 16), y(R * 16);
  std::vector<double> mean(16), invstd(16);
  std::vector<tk::Path> paths = tk::supported_paths();
  paths.push_back(tk::Path::generic);
  std::printf("CPU %s, batch %ld x 8 electrodes, median of %d, thread CPU ms per call\n", tk::cpu_model().c_str(), B, reps);
  std::printf("%-22s", "kernel");
  for (tk::Path p : paths) std::printf("%10s", tk::path_name(p));
  std::printf("\n");
  struct Row {
    const char* name;
    std::function<void(tk::Path)> f;
  };
  const std::vector<Row> rows = {
      {"conv1+pool fwd", [&](tk::Path p) { tk::conv_pool_forward(x1.data(), w1.data(), b.data(), o1.data(), a1.data(), s1, true, sl, p); }},
      {"conv1+pool bwd", [&](tk::Path p) { tk::conv_pool_backward(x1.data(), w1.data(), o1.data(), a1.data(), g1.data(), dx1.data(), dw.data(), db.data(), s1, true, sl, p); }},
      {"conv2+pool fwd", [&](tk::Path p) { tk::conv_pool_forward(x2.data(), w2.data(), b.data(), o2.data(), a2.data(), s2, true, sl, p); }},
      {"conv2+pool bwd", [&](tk::Path p) { tk::conv_pool_backward(x2.data(), w2.data(), o2.data(), a2.data(), g2.data(), dx2.data(), dw.data(), db.data(), s2, true, sl, p); }},
      {"batch norm fwd", [&](tk::Path p) { tk::batch_norm_forward(x2.data(), b.data(), b.data(), y.data(), mean.data(), invstd.data(), R, 16, 1e-5, p); }},
      {"batch norm bwd", [&](tk::Path p) { tk::batch_norm_backward(x2.data(), g1.data(), b.data(), mean.data(), invstd.data(), y.data(), dw.data(), db.data(), R, 16, p); }},
      {"up 16->16 fwd", [&](tk::Path p) { tk::up_conv_forward(o2.data(), box1.data(), b.data(), uo1.data(), u1, true, sl, p); }},
      {"up 16->16 bwd", [&](tk::Path p) { tk::up_conv_backward(o2.data(), box1.data(), uo1.data(), g1.data(), dz1.data(), dw.data(), db.data(), u1, true, sl, p); }},
      {"up 16->1 fwd", [&](tk::Path p) { tk::up_conv_forward(x2.data(), box2.data(), b.data(), uo2.data(), u2, false, sl, p); }},
      {"up 16->1 bwd", [&](tk::Path p) { tk::up_conv_backward(x2.data(), box2.data(), uo2.data(), gu2.data(), dz2.data(), dw.data(), db.data(), u2, false, sl, p); }},
  };
  std::vector<double> total(paths.size(), 0.0);
  for (const Row& r : rows) {
    std::printf("%-22s", r.name);
    for (std::size_t i = 0; i < paths.size(); ++i) {
      const double ms = median_ms([&] { r.f(paths[i]); }, reps);
      total[i] += ms;
      std::printf("%10.1f", ms);
    }
    std::printf("\n");
  }
  std::printf("%-22s", "total");
  for (double t : total) std::printf("%10.1f", t);
  std::printf("\n");
  return 0;
}
