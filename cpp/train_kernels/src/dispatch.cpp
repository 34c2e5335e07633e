// Path selection (cpuid + GAITCAST_TRAIN_KERNELS) and the public entry points: the Table I shapes
// in float32 go to the chosen path's vectorised table, everything else to the generic loops.
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "fast_table.hpp"
#include "generic_kernels.hpp"
#include "gaitcast/train_kernels.hpp"

namespace gaitcast::train_kernels {

namespace {

#if defined(__x86_64__)
// What each x86 path needs, as __builtin_cpu_supports names.
const std::vector<const char*>& features_of(Path p) {
  static const std::vector<const char*> avx512{"avx512f", "avx512vl", "avx512bw", "avx512dq", "avx2", "fma"};
  static const std::vector<const char*> avx2{"avx2", "fma"};
  static const std::vector<const char*> none;
  return p == Path::avx512 ? avx512 : p == Path::avx2 ? avx2 : none;
}
bool cpu_has(const char* f) {
  // __builtin_cpu_supports takes a string literal only, hence the list.
  const std::string s(f);
  if (s == "avx512f") return __builtin_cpu_supports("avx512f");
  if (s == "avx512vl") return __builtin_cpu_supports("avx512vl");
  if (s == "avx512bw") return __builtin_cpu_supports("avx512bw");
  if (s == "avx512dq") return __builtin_cpu_supports("avx512dq");
  if (s == "avx2") return __builtin_cpu_supports("avx2");
  if (s == "fma") return __builtin_cpu_supports("fma");
  return false;
}
#endif

std::string missing_features(Path p) {
  std::string out;
#if defined(__x86_64__)
  for (const char* f : features_of(p))
    if (!cpu_has(f)) out += (out.empty() ? "" : ", ") + std::string(f);
#else
  (void)p;
  out = "an x86-64 CPU";
#endif
  return out;
}

std::string names(const std::vector<Path>& ps) {
  std::string out;
  for (Path p : ps) out += (out.empty() ? "" : ", ") + std::string(path_name(p));
  return out;
}

const FastKernels& table(Path p) {
#if defined(__x86_64__)
  if (p == Path::avx512) return avx512::kernels();
  if (p == Path::avx2) return avx2::kernels();
#endif
  (void)p;
  return portable::kernels();
}

// The float32 Table I shapes; `path` generic (or any other shape) runs the generic loops.
bool vectorised(Path path) {
  if (path == Path::generic) return false;
  if (!path_supported(path))
    throw std::runtime_error(std::string("train_kernels: path ") + path_name(path) + " cannot run on this CPU (" +
                             cpu_model() + ": lacks " + missing_features(path) + ")");
  return true;
}

}  // namespace

const char* path_name(Path p) {
  switch (p) {
    case Path::generic: return "generic";
    case Path::portable: return "portable";
    case Path::avx2: return "avx2";
    case Path::avx512: return "avx512";
  }
  return "?";
}

Path path_from_name(const std::string& name) {
  for (Path p : {Path::generic, Path::portable, Path::avx2, Path::avx512})
    if (name == path_name(p)) return p;
  throw std::invalid_argument("train_kernels: unknown path '" + name +
                              "'; the paths are avx512, avx2, portable and generic");
}

bool path_supported(Path p) {
  if (p == Path::generic || p == Path::portable) return true;
#if defined(__x86_64__)
  return missing_features(p).empty();
#else
  return false;
#endif
}

std::vector<Path> supported_paths() {
  std::vector<Path> out;
  for (Path p : {Path::avx512, Path::avx2, Path::portable})
    if (path_supported(p)) out.push_back(p);
  return out;
}

Path best_path() { return supported_paths().front(); }

Path path_from_env(const char* value) {
  const std::string v = value ? value : "";
  if (v.empty() || v == "auto") return best_path();
  Path p;
  try {
    p = path_from_name(v);
  } catch (const std::invalid_argument&) {
    p = Path::generic;
  }
  if (p == Path::generic)  // the reference loops are for tests, not a path to train on
    throw std::invalid_argument("GAITCAST_TRAIN_KERNELS='" + v + "' is not a kernel path: use avx512, avx2, "
                                "portable or auto (unset = auto)");
  if (!path_supported(p))
    throw std::runtime_error("GAITCAST_TRAIN_KERNELS=" + v + " cannot run on this CPU (" + cpu_model() + ": lacks " +
                             missing_features(p) + "); it can run " + names(supported_paths()) +
                             ". Unset the variable or pick one of those.");
  return p;
}

Path active_path() {
  static const Path p = path_from_env(std::getenv("GAITCAST_TRAIN_KERNELS"));
  return p;
}

std::string cpu_model() {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind("model name", 0) == 0) {
      const auto start = line.find_first_not_of(" \t", line.find(':') + 1);
      if (start != std::string::npos) return line.substr(start);
    }
#if defined(__x86_64__)
  return "x86-64";
#elif defined(__aarch64__)
  return "aarch64";  // Arm kernels list no model name
#else
  return "unknown CPU";
#endif
}

// ---- shapes ------------------------------------------------------------------------------------------

ConvPoolShape conv_pool_shape(long n, long t, long j, int fi, int fo, int k, int p) {
  if (p < 1 || p > kMaxPool || k < 1 || k > kMaxKernel || fi < 1 || fi > kMaxFeatures || fo < 1 ||
      fo > kMaxFeatures)
    throw std::invalid_argument("conv_pool: pool must be 1-16, kernel 1-32, features 1-64");
  if (n < 0 || j < 0 || (j > 0 && (j - 1) * p + p + k - 1 > t))
    throw std::invalid_argument("conv_pool: J pooled outputs need (J - 1) * P + P + K - 1 <= T input samples");
  return ConvPoolShape{n, t, j, fi, fo, k, p};
}

UpConvShape up_conv_shape(long n, long j, int fi, int fo, int m, int stride) {
  if (stride < 1 || m < stride)
    throw std::invalid_argument("up_conv: stride must be >= 1 and the box kernel at least as long as the stride");
  if (j < 1) throw std::invalid_argument("up_conv: z needs at least one step");
  if (n < 0 || fi < 1 || fi > kMaxFeatures || fo < 1 || fo > kMaxFeatures)
    throw std::invalid_argument("up_conv: features must be 1-64");
  return UpConvShape{n, j, (j - 1) * stride + m, fi, fo, m, stride};
}

namespace {
void check_bn(long rows, int c) {
  if (c < 1 || c > kMaxChannels) throw std::invalid_argument("batch_norm: 1 to 1024 channels");
  if (rows < 1) throw std::invalid_argument("batch_norm: needs at least one row");
}
bool is_conv1(const ConvPoolShape& s) { return s.p == 5 && s.fo == 16 && s.k == 6 && s.fi == 1; }
bool is_conv2(const ConvPoolShape& s) { return s.p == 5 && s.fo == 16 && s.k == 5 && s.fi == 16; }
bool is_up_wide(const UpConvShape& s) { return s.s == 5 && s.fi == 16 && s.fo == 16 && s.m == 9; }
bool is_up_narrow(const UpConvShape& s) { return s.s == 5 && s.fi == 16 && s.fo == 1 && s.m == 10; }

template <class T>
void conv_fwd_generic(const T* x, const T* w, const T* b, T* out, std::uint8_t* arg, const ConvPoolShape& s, bool hs,
                      T sl) {
  generic::conv_pool_forward_generic<T, 0, 0, 0, 0>(x, w, b, out, arg, s, hs, sl);
}
template <class T>
void conv_bwd_generic(const T* x, const T* w, const T* out, const std::uint8_t* arg, const T* g, T* dx, T* dw, T* db,
                      const ConvPoolShape& s, bool hs, T sl) {
  if (s.fi >= 8) generic::conv_pool_backward_wide_generic<T, 0, 0, 0, 0>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
  else generic::conv_pool_backward_narrow_generic<T, 0, 0, 0, 0>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
}
}  // namespace

// ---- entry points ------------------------------------------------------------------------------------

void conv_pool_forward(const float* x, const float* w, const float* b, float* out, std::uint8_t* arg,
                       const ConvPoolShape& s, bool hs, float sl, Path path) {
  if ((is_conv1(s) || is_conv2(s)) && vectorised(path)) {
    const FastKernels& t = table(path);
    return (is_conv1(s) ? t.conv1_forward : t.conv2_forward)(x, w, b, out, arg, s, hs, sl);
  }
  conv_fwd_generic<float>(x, w, b, out, arg, s, hs, sl);
}
void conv_pool_forward(const double* x, const double* w, const double* b, double* out, std::uint8_t* arg,
                       const ConvPoolShape& s, bool hs, double sl, Path) {
  conv_fwd_generic<double>(x, w, b, out, arg, s, hs, sl);
}

void conv_pool_backward(const float* x, const float* w, const float* out, const std::uint8_t* arg, const float* g,
                        float* dx, float* dw, float* db, const ConvPoolShape& s, bool hs, float sl, Path path) {
  if ((is_conv1(s) || is_conv2(s)) && vectorised(path)) {
    const FastKernels& t = table(path);
    return (is_conv1(s) ? t.conv1_backward : t.conv2_backward)(x, w, out, arg, g, dx, dw, db, s, hs, sl);
  }
  conv_bwd_generic<float>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
}
void conv_pool_backward(const double* x, const double* w, const double* out, const std::uint8_t* arg,
                        const double* g, double* dx, double* dw, double* db, const ConvPoolShape& s, bool hs,
                        double sl, Path) {
  conv_bwd_generic<double>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
}

void batch_norm_forward(const float* x, const float* gamma, const float* beta, float* y, double* mean,
                        double* invstd, long rows, int c, double eps, Path path) {
  check_bn(rows, c);
  if (c == 16 && vectorised(path)) return table(path).bn_forward(x, gamma, beta, y, mean, invstd, rows, eps);
  if (c == 16) return generic::batch_norm_forward<float, 16>(x, gamma, beta, y, mean, invstd, rows, c, eps);
  generic::batch_norm_forward<float, 0>(x, gamma, beta, y, mean, invstd, rows, c, eps);
}
void batch_norm_forward(const double* x, const double* gamma, const double* beta, double* y, double* mean,
                        double* invstd, long rows, int c, double eps, Path) {
  check_bn(rows, c);
  if (c == 16) return generic::batch_norm_forward<double, 16>(x, gamma, beta, y, mean, invstd, rows, c, eps);
  generic::batch_norm_forward<double, 0>(x, gamma, beta, y, mean, invstd, rows, c, eps);
}

void batch_norm_backward(const float* x, const float* g, const float* gamma, const double* mean,
                         const double* invstd, float* dx, float* dgamma, float* dbeta, long rows, int c, Path path) {
  check_bn(rows, c);
  if (c == 16 && vectorised(path))
    return table(path).bn_backward(x, g, gamma, mean, invstd, dx, dgamma, dbeta, rows);
  if (c == 16) return generic::batch_norm_backward<float, 16>(x, g, gamma, mean, invstd, dx, dgamma, dbeta, rows, c);
  generic::batch_norm_backward<float, 0>(x, g, gamma, mean, invstd, dx, dgamma, dbeta, rows, c);
}
void batch_norm_backward(const double* x, const double* g, const double* gamma, const double* mean,
                         const double* invstd, double* dx, double* dgamma, double* dbeta, long rows, int c, Path) {
  check_bn(rows, c);
  if (c == 16) return generic::batch_norm_backward<double, 16>(x, g, gamma, mean, invstd, dx, dgamma, dbeta, rows, c);
  generic::batch_norm_backward<double, 0>(x, g, gamma, mean, invstd, dx, dgamma, dbeta, rows, c);
}

void up_conv_forward(const float* z, const float* box, const float* b, float* out, const UpConvShape& s, bool hs,
                     float sl, Path path) {
  if ((is_up_wide(s) || is_up_narrow(s)) && vectorised(path)) {
    std::vector<float> scratch(static_cast<std::size_t>(up_scratch_floats(s)));
    const FastKernels& t = table(path);
    return (is_up_wide(s) ? t.up_wide_forward : t.up_narrow_forward)(z, box, b, out, s, hs, sl, scratch.data());
  }
  generic::up_conv_forward_generic<float>(z, box, b, out, s, hs, sl);
}
void up_conv_forward(const double* z, const double* box, const double* b, double* out, const UpConvShape& s, bool hs,
                     double sl, Path) {
  generic::up_conv_forward_generic<double>(z, box, b, out, s, hs, sl);
}

void up_conv_backward(const float* z, const float* box, const float* out, const float* g, float* dz, float* dbox,
                      float* db, const UpConvShape& s, bool hs, float sl, Path path) {
  if ((is_up_wide(s) || is_up_narrow(s)) && vectorised(path)) {
    std::vector<float> scratch(static_cast<std::size_t>(up_scratch_floats(s)));
    const FastKernels& t = table(path);
    return (is_up_wide(s) ? t.up_wide_backward : t.up_narrow_backward)(z, box, out, g, dz, dbox, db, s, hs, sl,
                                                                       scratch.data());
  }
  generic::up_conv_backward_generic<float>(z, box, out, g, dz, dbox, db, s, hs, sl);
}
void up_conv_backward(const double* z, const double* box, const double* out, const double* g, double* dz,
                      double* dbox, double* db, const UpConvShape& s, bool hs, double sl, Path) {
  generic::up_conv_backward_generic<double>(z, box, out, g, dz, dbox, db, s, hs, sl);
}

}  // namespace gaitcast::train_kernels
