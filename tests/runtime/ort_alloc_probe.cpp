// Development probe (not built by CMake; docs/bundle.md "No heap allocation in steady state"):
// counts operator new and malloc/posix_memalign/aligned_alloc per ONNX Runtime Run() in steady
// state under several session options. Build and run:
//   g++ -O1 -std=c++17 -I.deps/onnxruntime/include tests/runtime/ort_alloc_probe.cpp -o /tmp/ort_alloc_probe -ldl
//   ORT_DISABLE_TELEMETRY=1 /tmp/ort_alloc_probe LIBONNXRUNTIME MODEL.onnx C L [one]
// (input "window" (1, C, L) float32 or the model's first input; "one": only the runtime's options).
#define ORT_API_MANUAL_INIT
#include <onnxruntime_cxx_api.h>
#include <dlfcn.h>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>
#include <vector>
static std::atomic<bool> g_on{false};
static std::atomic<long> g_n{0};
static std::atomic<long> g_m{0};
extern "C" void* __libc_malloc(size_t);
extern "C" void* __libc_memalign(size_t, size_t);
extern "C" void* malloc(size_t n) { if (g_on.load(std::memory_order_relaxed)) g_m++; return __libc_malloc(n); }
extern "C" int posix_memalign(void** p, size_t a, size_t n) { if (g_on.load(std::memory_order_relaxed)) g_m++; *p = __libc_memalign(a, n); return *p ? 0 : 12; }
extern "C" void* aligned_alloc(size_t a, size_t n) { if (g_on.load(std::memory_order_relaxed)) g_m++; return __libc_memalign(a, n); }
void* operator new(std::size_t n) {
  if (g_on.load()) {
    g_n++;
  }
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

int main(int argc, char** argv) {
  const char* lib = argv[1];
  const char* model = argv[2];
  int C = std::atoi(argv[3]), L = std::atoi(argv[4]);
  void* h = dlopen(lib, RTLD_NOW | RTLD_LOCAL);
  auto base = reinterpret_cast<const OrtApiBase* (*)()>(dlsym(h, "OrtGetApiBase"))();
  Ort::InitApi(base->GetApi(ORT_API_VERSION));
  Ort::Env env(ORT_LOGGING_LEVEL_WARNING, "probe");
  struct Cfg { const char* name; bool mempat, arena, seq_bind, envalloc; int opt; const char* extra_k; const char* extra_v; };
  std::vector<Cfg> cfgs = {
      {"default (ALL, arena, mem pattern)", true, true, true, false, 99, nullptr, nullptr},
      {"no mem pattern", false, true, true, false, 99, nullptr, nullptr},
      {"no cpu arena", true, false, true, false, 99, nullptr, nullptr},
      {"no arena, no mem pattern", false, false, true, false, 99, nullptr, nullptr},
      {"use_env_allocators", true, true, true, true, 99, nullptr, nullptr},
      {"opt level basic", true, true, true, false, 1, nullptr, nullptr},
      {"opt level disabled", true, true, true, false, 0, nullptr, nullptr},
      {"disable_prepacking", true, true, true, false, 99, "session.disable_prepacking", "1"},
      {"plain Run (no IoBinding)", true, true, false, false, 99, nullptr, nullptr},
  };
  if (argc > 5 && std::string(argv[5]) == "one") cfgs.resize(1);
  for (auto& c : cfgs) {
    Ort::SessionOptions o;
    o.SetIntraOpNumThreads(1);
    o.SetInterOpNumThreads(1);
    o.SetExecutionMode(ORT_SEQUENTIAL);
    o.SetGraphOptimizationLevel(c.opt == 99 ? ORT_ENABLE_ALL : c.opt == 1 ? ORT_ENABLE_BASIC : ORT_DISABLE_ALL);
    o.AddConfigEntry("session.intra_op.allow_spinning", "0");
    if (!c.mempat) o.DisableMemPattern();
    if (!c.arena) o.DisableCpuMemArena();
    if (c.envalloc) o.AddConfigEntry("session.use_env_allocators", "1");
    if (c.extra_k) o.AddConfigEntry(c.extra_k, c.extra_v);
    Ort::Session s(env, model, o);
    auto mem = Ort::MemoryInfo::CreateCpu(OrtArenaAllocator, OrtMemTypeDefault);
    std::vector<float> in(static_cast<size_t>(C) * L, 0.1f);
    int64_t shape[3] = {1, C, L};
    Ort::Value x = Ort::Value::CreateTensor<float>(mem, in.data(), in.size(), shape, 3);
    Ort::AllocatorWithDefaultOptions a;
    std::string in_name = s.GetInputNameAllocated(0, a).get();
    std::vector<std::string> out_names;
    std::vector<std::vector<float>> bufs;
    std::vector<Ort::Value> outs;
    for (size_t i = 0; i < s.GetOutputCount(); ++i) {
      out_names.push_back(s.GetOutputNameAllocated(i, a).get());
      auto sh = s.GetOutputTypeInfo(i).GetTensorTypeAndShapeInfo().GetShape();
      size_t n = 1;
      for (auto d : sh) n *= d;
      bufs.emplace_back(n);
      outs.push_back(Ort::Value::CreateTensor<float>(mem, bufs.back().data(), n, sh.data(), sh.size()));
    }
    Ort::IoBinding b(s);
    b.BindInput(in_name.c_str(), x);
    for (size_t i = 0; i < outs.size(); ++i) b.BindOutput(out_names[i].c_str(), outs[i]);
    Ort::RunOptions ro;
    std::vector<const char*> ins = {in_name.c_str()};
    std::vector<const char*> onames;
    for (auto& n : out_names) onames.push_back(n.c_str());
    auto once = [&] {
      if (c.seq_bind) s.Run(ro, b);
      else s.Run(ro, ins.data(), &x, 1, onames.data(), outs.data(), outs.size());
    };
    for (int i = 0; i < 10; ++i) once();
    long mn = 1 << 30, mx = 0, mm = 0;
    for (int i = 0; i < 20; ++i) {
      g_n = 0;
      g_m = 0;
      g_on = true;
      once();
      g_on = false;
      mn = std::min(mn, g_n.load());
      mx = std::max(mx, g_n.load());
      mm = std::max(mm, g_m.load());
    }
    std::printf("%-40s %ld..%ld operator new, %ld malloc/posix_memalign/aligned_alloc (incl. those of new) per Run\n", c.name, mn, mx, mm);
  }
}
