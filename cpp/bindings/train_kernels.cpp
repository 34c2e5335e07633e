// gaitcast._core.train: the fused conv + max-pool training kernels (conv_pool_kernels.hpp) on
// C-contiguous float32/float64 buffers that the caller allocates (torch tensors via .numpy()).
// The fast paths are AVX-512 only and picked at run time (the generic loops run anywhere).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>
#include <string>
#include <type_traits>

#include "batch_norm_fast.hpp"
#include "batch_norm_kernels.hpp"
#include "conv_pool_kernels.hpp"
#include "up_conv_kernels.hpp"

namespace py = pybind11;
using gaitcast::train::ConvPoolShape;

namespace {

#define GC_AVX512 __attribute__((target("avx512f,avx512vl,avx512bw,avx512dq,avx2,fma")))

bool has_avx512() {
  static const bool yes = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                          __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq");
  return yes;
}

using gaitcast::train::conv_pool_backward_narrow_fast;
using gaitcast::train::conv_pool_backward_wide_fast;
using gaitcast::train::conv_pool_forward_fast;

// The two Table I layers (conv 6 on 1 feature, conv 5 on 16; pool 5; 16 filters) in float32 on
// AVX-512 take the fast paths; everything else (other shapes, float64, older CPUs) the generic loops.
enum class Path { generic, conv1, conv2 };
Path path_of(const ConvPoolShape& s, bool f32, bool generic) {
  if (generic || !f32 || !has_avx512() || s.p != 5 || s.fo != 16) return Path::generic;
  if (s.k == 6 && s.fi == 1) return Path::conv1;
  if (s.k == 5 && s.fi == 16) return Path::conv2;
  return Path::generic;
}

GC_AVX512 void fwd_fast(Path p, const float* x, const float* w, const float* b, float* out, std::uint8_t* arg,
                        const ConvPoolShape& s, bool hs, float sl) {
  if (p == Path::conv1) conv_pool_forward_fast<5, 6, 1>(x, w, b, out, arg, s, hs, sl);
  else conv_pool_forward_fast<5, 5, 16>(x, w, b, out, arg, s, hs, sl);
}
GC_AVX512 void bwd_fast(Path p, const float* x, const float* w, const float* out, const std::uint8_t* arg,
                        const float* g, float* dx, float* dw, float* db, const ConvPoolShape& s, bool hs, float sl) {
  if (p == Path::conv1) conv_pool_backward_narrow_fast<5, 6>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
  else conv_pool_backward_wide_fast<5, 5>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
}
template <class T>
void fwd_generic(const T* x, const T* w, const T* b, T* out, std::uint8_t* arg, const ConvPoolShape& s, bool hs,
                 T sl) {
  gaitcast::train::conv_pool_forward_generic<T, 0, 0, 0, 0>(x, w, b, out, arg, s, hs, sl);
}
template <class T>
void bwd_generic(const T* x, const T* w, const T* out, const std::uint8_t* arg, const T* g, T* dx, T* dw, T* db,
                 const ConvPoolShape& s, bool hs, T sl) {
  if (s.fi >= 8) gaitcast::train::conv_pool_backward_wide_generic<T, 0, 0, 0, 0>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
  else gaitcast::train::conv_pool_backward_narrow_generic<T, 0, 0, 0, 0>(x, w, out, arg, g, dx, dw, db, s, hs, sl);
}

// Checks one buffer: dtype, C-contiguity, writability and exact shape, naming the argument.
template <class E>
E* buffer(const py::array& a, const char* what, std::initializer_list<long> shape, bool write) {
  if (!a.dtype().is(py::dtype::of<E>()))
    throw py::type_error(std::string(what) + " must have dtype " +
                         std::string(py::str(py::dtype::of<E>())) + ", got " + std::string(py::str(a.dtype())));
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(what) + " must be C-contiguous (call .contiguous())");
  if (write && !a.writeable()) throw py::value_error(std::string(what) + " must be writeable");
  std::string want = "(", got = "(";
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  int d = 0;
  for (long v : shape) {
    want += std::to_string(v) + (d + 1 < static_cast<int>(shape.size()) ? ", " : ")");
    if (ok && a.shape(d) != v) ok = false;
    ++d;
  }
  for (py::ssize_t i = 0; i < a.ndim(); ++i) got += std::to_string(a.shape(i)) + (i + 1 < a.ndim() ? ", " : ")");
  if (!ok) throw py::value_error(std::string(what) + " must have shape " + want + ", got " + got);
  return static_cast<E*>(const_cast<void*>(a.data()));
}

ConvPoolShape shape_of(const py::array& x, const py::array& w, long j, int p) {
  if (x.ndim() != 3) throw py::value_error("conv_pool: x must be (N, T, F_in)");
  if (w.ndim() != 3) throw py::value_error("conv_pool: weight must be (F_out, F_in, K)");
  ConvPoolShape s{x.shape(0), x.shape(1), j, static_cast<int>(x.shape(2)), static_cast<int>(w.shape(0)),
                  static_cast<int>(w.shape(2)), p};
  if (s.p < 1 || s.p > gaitcast::train::kMaxPool || s.k < 1 || s.k > gaitcast::train::kMaxKernel ||
      s.fi > gaitcast::train::kMaxFeatures || s.fo > gaitcast::train::kMaxFeatures || w.shape(1) != s.fi)
    throw py::value_error("conv_pool: pool must be 1-16, kernel 1-32, features <= 64, weight (F_out, F_in, K)");
  if (j < 0 || (j > 0 && (j - 1) * p + p + s.k - 1 > s.t))
    throw py::value_error("conv_pool: J pooled outputs need (J - 1) * P + P + K - 1 <= T input samples");
  return s;
}

template <class T>
void forward_t(const py::array& x, const py::array& w, const py::array& b, const py::array& out,
               const py::array& arg, long j, int p, py::object slope, bool generic) {
  const ConvPoolShape s = shape_of(x, w, j, p);
  const T* xp = buffer<T>(x, "conv_pool: x", {s.n, s.t, s.fi}, false);
  const T* wp = buffer<T>(w, "conv_pool: weight", {s.fo, s.fi, s.k}, false);
  const T* bp = buffer<T>(b, "conv_pool: bias", {s.fo}, false);
  T* op = buffer<T>(out, "conv_pool: out", {s.n, s.j, s.fo}, true);
  auto* ap = buffer<std::uint8_t>(arg, "conv_pool: arg", {s.n, s.j, s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = hs ? slope.cast<T>() : T(0);
  const Path path = path_of(s, std::is_same_v<T, float>, generic);
  py::gil_scoped_release release;
  if constexpr (std::is_same_v<T, float>)
    if (path != Path::generic) return fwd_fast(path, xp, wp, bp, op, ap, s, hs, sl);
  fwd_generic<T>(xp, wp, bp, op, ap, s, hs, sl);
}

template <class T>
void backward_t(const py::array& x, const py::array& w, const py::array& out, const py::array& arg,
                const py::array& g, py::object dx, const py::array& dw, const py::array& db, int p,
                py::object slope, bool generic) {
  const ConvPoolShape s = shape_of(x, w, out.ndim() == 3 ? out.shape(1) : -1, p);
  const T* xp = buffer<T>(x, "conv_pool: x", {s.n, s.t, s.fi}, false);
  const T* wp = buffer<T>(w, "conv_pool: weight", {s.fo, s.fi, s.k}, false);
  const T* op = buffer<T>(out, "conv_pool: out", {s.n, s.j, s.fo}, false);
  const auto* ap = buffer<std::uint8_t>(arg, "conv_pool: arg", {s.n, s.j, s.fo}, false);
  const T* gp = buffer<T>(g, "conv_pool: grad", {s.n, s.j, s.fo}, false);
  T* dxp = dx.is_none() ? nullptr : buffer<T>(dx.cast<py::array>(), "conv_pool: dx", {s.n, s.t, s.fi}, true);
  T* dwp = buffer<T>(dw, "conv_pool: dw", {s.fo, s.fi, s.k}, true);
  T* dbp = buffer<T>(db, "conv_pool: db", {s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = hs ? slope.cast<T>() : T(0);
  const Path path = path_of(s, std::is_same_v<T, float>, generic);
  py::gil_scoped_release release;
  if constexpr (std::is_same_v<T, float>)
    if (path != Path::generic) return bwd_fast(path, xp, wp, op, ap, gp, dxp, dwp, dbp, s, hs, sl);
  bwd_generic<T>(xp, wp, op, ap, gp, dxp, dwp, dbp, s, hs, sl);
}

// Batch norm: float32 with 16 channels (Table I) on AVX-512 takes the fast path, the rest the loops.
template <class T, int C>
GC_AVX512 void bn_fwd_avx512(const T* x, const T* g, const T* b, T* y, double* m, double* is, long r, int c, double e) {
  gaitcast::train::batch_norm_forward<T, C>(x, g, b, y, m, is, r, c, e);
}
template <class T, int C>
void bn_fwd_base(const T* x, const T* g, const T* b, T* y, double* m, double* is, long r, int c, double e) {
  gaitcast::train::batch_norm_forward<T, C>(x, g, b, y, m, is, r, c, e);
}
template <class T, int C>
GC_AVX512 void bn_bwd_avx512(const T* x, const T* g, const T* ga, const double* m, const double* is, T* dx, T* dg,
                             T* db, long r, int c) {
  gaitcast::train::batch_norm_backward<T, C>(x, g, ga, m, is, dx, dg, db, r, c);
}
template <class T, int C>
void bn_bwd_base(const T* x, const T* g, const T* ga, const double* m, const double* is, T* dx, T* dg, T* db, long r,
                 int c) {
  gaitcast::train::batch_norm_backward<T, C>(x, g, ga, m, is, dx, dg, db, r, c);
}

GC_AVX512 void bn_fwd_fast(const float* x, const float* g, const float* b, float* y, double* m, double* is, long r,
                           double e) {
  gaitcast::train::batch_norm_forward_fast(x, g, b, y, m, is, r, e);
}
GC_AVX512 void bn_bwd_fast(const float* x, const float* g, const float* ga, const double* m, const double* is,
                           float* dx, float* dg, float* db, long r) {
  gaitcast::train::batch_norm_backward_fast(x, g, ga, m, is, dx, dg, db, r);
}

long bn_rows(const py::array& x) {
  if (x.ndim() != 2) throw py::value_error("batch_norm: x must be (rows, channels)");
  if (x.shape(1) < 1 || x.shape(1) > gaitcast::train::kMaxChannels)
    throw py::value_error("batch_norm: 1 to 1024 channels");
  if (x.shape(0) < 1) throw py::value_error("batch_norm: needs at least one row");
  return x.shape(0);
}

template <class T>
void bn_forward_t(const py::array& x, const py::array& ga, const py::array& be, const py::array& y,
                  const py::array& mean, const py::array& invstd, double eps) {
  const long R = bn_rows(x);
  const long C = x.shape(1);
  const T* xp = buffer<T>(x, "batch_norm: x", {R, C}, false);
  const T* gp = buffer<T>(ga, "batch_norm: weight", {C}, false);
  const T* bp = buffer<T>(be, "batch_norm: bias", {C}, false);
  T* yp = buffer<T>(y, "batch_norm: out", {R, C}, true);
  double* mp = buffer<double>(mean, "batch_norm: mean", {C}, true);
  double* ip = buffer<double>(invstd, "batch_norm: invstd", {C}, true);
  const int c = static_cast<int>(C);
  py::gil_scoped_release release;
  if constexpr (std::is_same_v<T, float>)
    if (c == 16 && has_avx512()) return bn_fwd_fast(xp, gp, bp, yp, mp, ip, R, eps);
  if (has_avx512()) (c == 16 ? bn_fwd_avx512<T, 16> : bn_fwd_avx512<T, 0>)(xp, gp, bp, yp, mp, ip, R, c, eps);
  else (c == 16 ? bn_fwd_base<T, 16> : bn_fwd_base<T, 0>)(xp, gp, bp, yp, mp, ip, R, c, eps);
}

template <class T>
void bn_backward_t(const py::array& x, const py::array& g, const py::array& ga, const py::array& mean,
                   const py::array& invstd, py::object dx, const py::array& dg, const py::array& db) {
  const long R = bn_rows(x);
  const long C = x.shape(1);
  const T* xp = buffer<T>(x, "batch_norm: x", {R, C}, false);
  const T* gp = buffer<T>(g, "batch_norm: grad", {R, C}, false);
  const T* wp = buffer<T>(ga, "batch_norm: weight", {C}, false);
  const double* mp = buffer<double>(mean, "batch_norm: mean", {C}, false);
  const double* ip = buffer<double>(invstd, "batch_norm: invstd", {C}, false);
  T* dxp = dx.is_none() ? nullptr : buffer<T>(dx.cast<py::array>(), "batch_norm: dx", {R, C}, true);
  T* dgp = buffer<T>(dg, "batch_norm: dweight", {C}, true);
  T* dbp = buffer<T>(db, "batch_norm: dbias", {C}, true);
  const int c = static_cast<int>(C);
  py::gil_scoped_release release;
  if constexpr (std::is_same_v<T, float>)
    if (c == 16 && has_avx512()) return bn_bwd_fast(xp, gp, wp, mp, ip, dxp, dgp, dbp, R);
  if (has_avx512()) (c == 16 ? bn_bwd_avx512<T, 16> : bn_bwd_avx512<T, 0>)(xp, gp, wp, mp, ip, dxp, dgp, dbp, R, c);
  else (c == 16 ? bn_bwd_base<T, 16> : bn_bwd_base<T, 0>)(xp, gp, wp, mp, ip, dxp, dgp, dbp, R, c);
}

// Upsample + transposed conv: the decoder's two layers (16 -> 16 with 9 box taps, 16 -> 1 with 10, stride
// 5) in float32 on AVX-512 take the fast paths, the rest the generic loops.
using gaitcast::train::UpConvShape;
enum class UpPath { generic, wide, narrow };
UpPath up_path_of(const UpConvShape& s, bool f32, bool generic) {
  if (generic || !f32 || !has_avx512() || s.s != 5 || s.fi != 16) return UpPath::generic;
  if (s.fo == 16 && s.m == 9) return UpPath::wide;
  if (s.fo == 1 && s.m == 10) return UpPath::narrow;
  return UpPath::generic;
}
GC_AVX512 void up_fwd_fast(UpPath p, const float* z, const float* box, const float* b, float* out,
                           const UpConvShape& s, bool hs, float sl) {
  if (p == UpPath::wide) gaitcast::train::up_conv_forward_wide<5, 9>(z, box, b, out, s, hs, sl);
  else gaitcast::train::up_conv_forward_narrow<5, 10>(z, box, b, out, s, hs, sl);
}
GC_AVX512 void up_bwd_fast(UpPath p, const float* z, const float* box, const float* out, const float* g, float* dz,
                           float* dbox, float* db, const UpConvShape& s, bool hs, float sl) {
  if (p == UpPath::wide) gaitcast::train::up_conv_backward_wide<5, 9>(z, box, out, g, dz, dbox, db, s, hs, sl);
  else gaitcast::train::up_conv_backward_narrow<5, 10>(z, box, out, g, dz, dbox, db, s, hs, sl);
}

UpConvShape up_shape_of(const py::array& z, const py::array& box, int stride) {
  if (z.ndim() != 3) throw py::value_error("up_conv: z must be (N, J, F_in)");
  if (box.ndim() != 3) throw py::value_error("up_conv: box must be (F_in, F_out, M)");
  if (stride < 1 || box.shape(2) < stride)
    throw py::value_error("up_conv: stride must be >= 1 and the box kernel at least as long as the stride");
  if (z.shape(1) < 1) throw py::value_error("up_conv: z needs at least one step");
  const long j = z.shape(1);
  return UpConvShape{z.shape(0), j, (j - 1) * stride + static_cast<long>(box.shape(2)), static_cast<int>(z.shape(2)),
                     static_cast<int>(box.shape(1)), static_cast<int>(box.shape(2)), stride};
}

template <class T>
void up_forward_t(const py::array& z, const py::array& box, const py::array& b, const py::array& out, int stride,
                  py::object slope, bool generic) {
  const UpConvShape s = up_shape_of(z, box, stride);
  const T* zp = buffer<T>(z, "up_conv: z", {s.n, s.j, s.fi}, false);
  const T* wp = buffer<T>(box, "up_conv: box", {s.fi, s.fo, s.m}, false);
  const T* bp = buffer<T>(b, "up_conv: bias", {s.fo}, false);
  T* op = buffer<T>(out, "up_conv: out", {s.n, s.l, s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = hs ? slope.cast<T>() : T(0);
  const UpPath path = up_path_of(s, std::is_same_v<T, float>, generic);
  py::gil_scoped_release release;
  if constexpr (std::is_same_v<T, float>)
    if (path != UpPath::generic) return up_fwd_fast(path, zp, wp, bp, op, s, hs, sl);
  gaitcast::train::up_conv_forward_generic<T>(zp, wp, bp, op, s, hs, sl);
}

template <class T>
void up_backward_t(const py::array& z, const py::array& box, const py::array& out, const py::array& g, py::object dz,
                   const py::array& dbox, const py::array& db, int stride, py::object slope, bool generic) {
  const UpConvShape s = up_shape_of(z, box, stride);
  const T* zp = buffer<T>(z, "up_conv: z", {s.n, s.j, s.fi}, false);
  const T* wp = buffer<T>(box, "up_conv: box", {s.fi, s.fo, s.m}, false);
  const T* op = buffer<T>(out, "up_conv: out", {s.n, s.l, s.fo}, false);
  const T* gp = buffer<T>(g, "up_conv: grad", {s.n, s.l, s.fo}, false);
  T* dzp = dz.is_none() ? nullptr : buffer<T>(dz.cast<py::array>(), "up_conv: dz", {s.n, s.j, s.fi}, true);
  T* dwp = buffer<T>(dbox, "up_conv: dbox", {s.fi, s.fo, s.m}, true);
  T* dbp = buffer<T>(db, "up_conv: db", {s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = hs ? slope.cast<T>() : T(0);
  const UpPath path = up_path_of(s, std::is_same_v<T, float>, generic);
  py::gil_scoped_release release;
  if constexpr (std::is_same_v<T, float>)
    if (path != UpPath::generic) return up_bwd_fast(path, zp, wp, op, gp, dzp, dwp, dbp, s, hs, sl);
  gaitcast::train::up_conv_backward_generic<T>(zp, wp, op, gp, dzp, dwp, dbp, s, hs, sl);
}

bool is_f64(const py::array& x) { return x.dtype().is(py::dtype::of<double>()); }

}  // namespace

void bind_train(py::module_& m) {
  m.def("conv_pool_forward",
        [](const py::array& x, const py::array& w, const py::array& b, const py::array& out, const py::array& arg,
           long j, int p, py::object slope, bool generic) {
          if (is_f64(x)) forward_t<double>(x, w, b, out, arg, j, p, slope, generic);
          else forward_t<float>(x, w, b, out, arg, j, p, slope, generic);
        },
        py::arg("x"), py::arg("weight"), py::arg("bias"), py::arg("out"), py::arg("arg"), py::arg("pooled"),
        py::arg("pool"), py::arg("slope"), py::arg("generic") = false,
        "Fused conv (weight (F_out, F_in, K), no padding) + max-pool (P) + bias + LeakyReLU(slope or None) on "
        "channels-last x (N, T, F_in): fills out (N, J, F_out) and arg (uint8, the max's phase); generic=True skips the AVX-512 fast paths (tests)");
  m.def("conv_pool_backward",
        [](const py::array& x, const py::array& w, const py::array& out, const py::array& arg, const py::array& g,
           py::object dx, const py::array& dw, const py::array& db, int p, py::object slope, bool generic) {
          if (is_f64(x)) backward_t<double>(x, w, out, arg, g, dx, dw, db, p, slope, generic);
          else backward_t<float>(x, w, out, arg, g, dx, dw, db, p, slope, generic);
        },
        py::arg("x"), py::arg("weight"), py::arg("out"), py::arg("arg"), py::arg("grad"), py::arg("dx"),
        py::arg("dw"), py::arg("db"), py::arg("pool"), py::arg("slope"), py::arg("generic") = false,
        "Backward of conv_pool_forward: fills dx (or None), dw and db from grad = dL/dout");
  m.def("batch_norm_forward",
        [](const py::array& x, const py::array& w, const py::array& b, const py::array& y, const py::array& mean,
           const py::array& invstd, double eps) {
          if (is_f64(x)) bn_forward_t<double>(x, w, b, y, mean, invstd, eps);
          else bn_forward_t<float>(x, w, b, y, mean, invstd, eps);
        },
        py::arg("x"), py::arg("weight"), py::arg("bias"), py::arg("out"), py::arg("mean"), py::arg("invstd"),
        py::arg("eps"),
        "Training-mode batch norm over the rows of x (rows, C): fills out and the batch's mean and 1/std "
        "(float64, biased variance)");
  m.def("batch_norm_backward",
        [](const py::array& x, const py::array& g, const py::array& w, const py::array& mean, const py::array& invstd,
           py::object dx, const py::array& dw, const py::array& db) {
          if (is_f64(x)) bn_backward_t<double>(x, g, w, mean, invstd, dx, dw, db);
          else bn_backward_t<float>(x, g, w, mean, invstd, dx, dw, db);
        },
        py::arg("x"), py::arg("grad"), py::arg("weight"), py::arg("mean"), py::arg("invstd"), py::arg("dx"),
        py::arg("dweight"), py::arg("dbias"), "Backward of batch_norm_forward: fills dx (or None), dweight, dbias");
  m.def("up_conv_forward",
        [](const py::array& z, const py::array& box, const py::array& b, const py::array& out, int stride,
           py::object slope, bool generic) {
          if (is_f64(z)) up_forward_t<double>(z, box, b, out, stride, slope, generic);
          else up_forward_t<float>(z, box, b, out, stride, slope, generic);
        },
        py::arg("z"), py::arg("box"), py::arg("bias"), py::arg("out"), py::arg("stride"), py::arg("slope"),
        py::arg("generic") = false,
        "Stride-S transposed conv with kernel box (F_in, F_out, M) + bias + LeakyReLU(slope or None) on "
        "channels-last z (N, J, F_in): fills out (N, (J - 1) * S + M, F_out)");
  m.def("up_conv_backward",
        [](const py::array& z, const py::array& box, const py::array& out, const py::array& g, py::object dz,
           const py::array& dbox, const py::array& db, int stride, py::object slope, bool generic) {
          if (is_f64(z)) up_backward_t<double>(z, box, out, g, dz, dbox, db, stride, slope, generic);
          else up_backward_t<float>(z, box, out, g, dz, dbox, db, stride, slope, generic);
        },
        py::arg("z"), py::arg("box"), py::arg("out"), py::arg("grad"), py::arg("dz"), py::arg("dbox"), py::arg("db"),
        py::arg("stride"), py::arg("slope"), py::arg("generic") = false,
        "Backward of up_conv_forward: fills dz (or None), dbox and db from grad = dL/dout");
}
