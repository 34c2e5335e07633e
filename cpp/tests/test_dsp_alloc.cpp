// The streaming chain allocates nothing per call after construction. A global operator new that
// counts lets the test see every heap allocation in this binary.
#include <gtest/gtest.h>

#include <limits>

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "gaitcast/emg_preprocessor.hpp"

namespace {
std::atomic<long> g_allocations{0};
}

void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

TEST(EmgPreprocessorAllocation, ProcessNeverAllocatesAfterConstruction) {
  gaitcast::SosMatrix sos(2, 6);
  sos << 0.2, 0.4, 0.2, 1.0, -0.3, 0.1, 1.0, -2.0, 1.0, 1.0, -1.6, 0.7;
  Eigen::VectorXd mean = Eigen::VectorXd::Constant(8, 0.1), sd = Eigen::VectorXd::Constant(8, 2.0);
  gaitcast::EmgPreprocessor p(sos, 8, mean, sd);
  std::vector<float> in(2000 * 8, 0.5f), out(in.size());
  in[17] = std::numeric_limits<float>::quiet_NaN();
  const long before = g_allocations.load();
  for (std::size_t n : {0u, 1u, 60u, 255u, 256u, 257u, 2000u}) p.process(in.data(), out.data(), n);
  p.reset();
  p.clear_flags();
  EXPECT_EQ(g_allocations.load() - before, 0);
}
