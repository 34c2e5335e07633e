// process() allocates nothing in steady state: this binary counts every operator new.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <cstdio>
#include <new>

#include "gaitcast/runtime.hpp"
#include "runtime_fixtures.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocs{0};
}  // namespace

void* operator new(std::size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace gaitcast;
using namespace gaitcast_test;

TEST(RuntimeAlloc, CountingOperatorNewSeesAllocations) {
  g_allocs = 0;
  g_counting = true;
  auto* v = new std::vector<int>(100);
  g_counting = false;
  delete v;
  EXPECT_GE(g_allocs.load(), 2);  // the counter works, so a zero below means something
}

// ONNX Runtime's Run() itself allocates a fixed number of small blocks per call (its execution
// frame), even with pre-bound tensors; that is outside gaitcast's control. Measured here per model.
long ort_allocs_per_run(const std::string& model_path, int C, int L, std::vector<long>* each = nullptr,
                        const gaitcast::ort::SessionConfig& cfg = {}) {
  gaitcast::ort::Session s(gaitcast::ort::Library::load(), model_path, {{1, C, L}}, cfg);
  for (int i = 0; i < 5; ++i) s.run();
  long first = -1;
  for (int i = 0; i < 20; ++i) {
    g_allocs = 0;
    g_counting = true;
    s.run();
    g_counting = false;
    if (each) each->push_back(g_allocs.load());
    if (first < 0) first = g_allocs.load();
  }
  return first;
}

TEST(RuntimeAlloc, OrtRunAllocatesTheSameEveryCall) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  std::vector<long> each;
  const long n = ort_allocs_per_run(kData + "/decoupled/model.onnx", 3, 100, &each);
  for (long v : each) EXPECT_EQ(v, n);
  std::printf("ONNX Runtime Run(): %ld heap allocations per call (model.onnx of the fixture)\n", n);
}

// Regression guard. What the 33 are (measured per op with single-node models, docs/bundle.md):
// 13 per Run() whatever the model (execution frame, fetch bookkeeping), then about one per
// intermediate tensor object and kernel temporaries (MatMul's helper, broadcasting, reductions).
// Tensor data comes from the arena (no malloc in steady state); no session option removes the rest
// (mem pattern off: 34, arena off: 31 plus mallocs for the data, env allocators: 33). A change to
// the session options or the fixture that adds allocations fails here; another ONNX Runtime only prints.
TEST(RuntimeAlloc, OrtRunAllocationCountIsTheMeasuredOne) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  const std::string version = gaitcast::ort::Library::load()->version();
  const long n = ort_allocs_per_run(kData + "/decoupled/model.onnx", 3, 100);
  gaitcast::ort::SessionConfig unpacked;
  unpacked.prepack_weights = false;
  const long n_unpacked = ort_allocs_per_run(kData + "/decoupled/model.onnx", 3, 100, nullptr, unpacked);
  std::printf("ONNX Runtime %s Run(): %ld allocations per call, %ld with prepacking off\n", version.c_str(), n,
              n_unpacked);
  if (version.rfind("1.32.", 0) != 0) GTEST_SKIP() << "count measured for ONNX Runtime 1.32 only, this is " << version;
  EXPECT_EQ(n, 33);
  EXPECT_EQ(n_unpacked, 33);
}

TEST(RuntimeAlloc, ProcessAllocatesNothingBeyondOnnxRuntimeRunInSteadyState) {
  if (!have_ort()) GTEST_SKIP() << "GAITCAST_ORT_LIBRARY not set";
  int C = 0;
  const auto raw = read_recording(C);
  for (const std::string name : {"decoupled", "direct"}) {
    auto rt = Runtime::open(kData + "/" + name);
    const int L = rt->window_length();
    const long per_hop = ort_allocs_per_run(kData + "/" + name + "/model.onnx", C, L) +
                         (rt->bundle().has_timing ? ort_allocs_per_run(kData + "/" + name + "/timing.onnx", C, L) : 0);
    std::vector<Prediction> out;
    out.reserve(rt->max_predictions(300));
    const std::size_t n = raw.size() / C;
    // Warm-up: the first window and a few hops (ONNX Runtime's arena settles on its first runs).
    rt->process(raw.data(), 400, out);
    std::uint64_t counter = 400;
    BlockMeta meta;
    meta.first_counter = &counter;
    g_allocs = 0;
    g_counting = true;
    long predictions = 0;
    for (std::size_t pos = 400, k = 0; pos < n; ++k) {
      const std::size_t m = std::min<std::size_t>(n - pos, 1 + (k * 37) % 300);
      counter = pos;
      predictions += static_cast<long>(rt->process(&raw[pos * C], m, out, meta));
      pos += m;
    }
    g_counting = false;
    EXPECT_GT(predictions, 30) << name;
    EXPECT_EQ(g_allocs.load() - predictions * per_hop, 0)
        << name << ": heap allocations in process() beyond ONNX Runtime's own Run()";
  }
}
