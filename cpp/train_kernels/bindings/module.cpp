// gaitcast.training._kernels: the training kernels (gaitcast/train_kernels.hpp) on C-contiguous
// float32/float64 numpy buffers that the caller allocates (torch tensors via .numpy()). Only
// gaitcast.training imports it; the runtime module gaitcast._core does not contain these kernels.
// `path` = None runs the process's path (GAITCAST_TRAIN_KERNELS, else the CPU's best); tests name one.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "gaitcast/train_kernels.hpp"

namespace py = pybind11;
namespace tk = gaitcast::train_kernels;

namespace {

tk::Path path_of(const std::optional<std::string>& name) {
  return name ? tk::path_from_name(*name) : tk::active_path();
}

// Checks one buffer: dtype, C-contiguity, writability and exact shape, naming the argument.
template <class E>
E* buffer(const py::array& a, const char* what, std::initializer_list<long> shape, bool write) {
  if (!a.dtype().is(py::dtype::of<E>()))
    throw py::type_error(std::string(what) + " must have dtype " + std::string(py::str(py::dtype::of<E>())) +
                         ", got " + std::string(py::str(a.dtype())));
  if (!(a.flags() & py::array::c_style)) throw py::value_error(std::string(what) + " must be C-contiguous (call .contiguous())");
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

tk::ConvPoolShape conv_shape(const py::array& x, const py::array& w, long j, int p) {
  if (x.ndim() != 3) throw py::value_error("conv_pool: x must be (N, T, F_in)");
  if (w.ndim() != 3) throw py::value_error("conv_pool: weight must be (F_out, F_in, K)");
  if (w.shape(1) != x.shape(2)) throw py::value_error("conv_pool: weight must be (F_out, F_in, K) with x's F_in");
  return tk::conv_pool_shape(x.shape(0), x.shape(1), j, static_cast<int>(x.shape(2)), static_cast<int>(w.shape(0)),
                             static_cast<int>(w.shape(2)), p);
}

template <class T>
T slope_of(const py::object& slope) {
  return slope.is_none() ? T(0) : slope.cast<T>();
}

template <class T>
void conv_forward(const py::array& x, const py::array& w, const py::array& b, const py::array& out,
                  const py::array& arg, long j, int p, const py::object& slope, tk::Path path) {
  const tk::ConvPoolShape s = conv_shape(x, w, j, p);
  const T* xp = buffer<T>(x, "conv_pool: x", {s.n, s.t, s.fi}, false);
  const T* wp = buffer<T>(w, "conv_pool: weight", {s.fo, s.fi, s.k}, false);
  const T* bp = buffer<T>(b, "conv_pool: bias", {s.fo}, false);
  T* op = buffer<T>(out, "conv_pool: out", {s.n, s.j, s.fo}, true);
  auto* ap = buffer<std::uint8_t>(arg, "conv_pool: arg", {s.n, s.j, s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = slope_of<T>(slope);
  py::gil_scoped_release release;
  tk::conv_pool_forward(xp, wp, bp, op, ap, s, hs, sl, path);
}

template <class T>
void conv_backward(const py::array& x, const py::array& w, const py::array& out, const py::array& arg,
                   const py::array& g, const py::object& dx, const py::array& dw, const py::array& db, int p,
                   const py::object& slope, tk::Path path) {
  const tk::ConvPoolShape s = conv_shape(x, w, out.ndim() == 3 ? out.shape(1) : -1, p);
  const T* xp = buffer<T>(x, "conv_pool: x", {s.n, s.t, s.fi}, false);
  const T* wp = buffer<T>(w, "conv_pool: weight", {s.fo, s.fi, s.k}, false);
  const T* op = buffer<T>(out, "conv_pool: out", {s.n, s.j, s.fo}, false);
  const auto* ap = buffer<std::uint8_t>(arg, "conv_pool: arg", {s.n, s.j, s.fo}, false);
  const T* gp = buffer<T>(g, "conv_pool: grad", {s.n, s.j, s.fo}, false);
  T* dxp = dx.is_none() ? nullptr : buffer<T>(dx.cast<py::array>(), "conv_pool: dx", {s.n, s.t, s.fi}, true);
  T* dwp = buffer<T>(dw, "conv_pool: dw", {s.fo, s.fi, s.k}, true);
  T* dbp = buffer<T>(db, "conv_pool: db", {s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = slope_of<T>(slope);
  py::gil_scoped_release release;
  tk::conv_pool_backward(xp, wp, op, ap, gp, dxp, dwp, dbp, s, hs, sl, path);
}

long bn_rows(const py::array& x) {
  if (x.ndim() != 2) throw py::value_error("batch_norm: x must be (rows, channels)");
  return x.shape(0);
}

template <class T>
void bn_forward(const py::array& x, const py::array& ga, const py::array& be, const py::array& y,
                const py::array& mean, const py::array& invstd, double eps, tk::Path path) {
  const long R = bn_rows(x), C = x.shape(1);
  const T* xp = buffer<T>(x, "batch_norm: x", {R, C}, false);
  const T* gp = buffer<T>(ga, "batch_norm: weight", {C}, false);
  const T* bp = buffer<T>(be, "batch_norm: bias", {C}, false);
  T* yp = buffer<T>(y, "batch_norm: out", {R, C}, true);
  double* mp = buffer<double>(mean, "batch_norm: mean", {C}, true);
  double* ip = buffer<double>(invstd, "batch_norm: invstd", {C}, true);
  py::gil_scoped_release release;
  tk::batch_norm_forward(xp, gp, bp, yp, mp, ip, R, static_cast<int>(C), eps, path);
}

template <class T>
void bn_backward(const py::array& x, const py::array& g, const py::array& ga, const py::array& mean,
                 const py::array& invstd, const py::object& dx, const py::array& dg, const py::array& db,
                 tk::Path path) {
  const long R = bn_rows(x), C = x.shape(1);
  const T* xp = buffer<T>(x, "batch_norm: x", {R, C}, false);
  const T* gp = buffer<T>(g, "batch_norm: grad", {R, C}, false);
  const T* wp = buffer<T>(ga, "batch_norm: weight", {C}, false);
  const double* mp = buffer<double>(mean, "batch_norm: mean", {C}, false);
  const double* ip = buffer<double>(invstd, "batch_norm: invstd", {C}, false);
  T* dxp = dx.is_none() ? nullptr : buffer<T>(dx.cast<py::array>(), "batch_norm: dx", {R, C}, true);
  T* dgp = buffer<T>(dg, "batch_norm: dweight", {C}, true);
  T* dbp = buffer<T>(db, "batch_norm: dbias", {C}, true);
  py::gil_scoped_release release;
  tk::batch_norm_backward(xp, gp, wp, mp, ip, dxp, dgp, dbp, R, static_cast<int>(C), path);
}

tk::UpConvShape up_shape(const py::array& z, const py::array& box, int stride) {
  if (z.ndim() != 3) throw py::value_error("up_conv: z must be (N, J, F_in)");
  if (box.ndim() != 3) throw py::value_error("up_conv: box must be (F_in, F_out, M)");
  return tk::up_conv_shape(z.shape(0), z.shape(1), static_cast<int>(z.shape(2)), static_cast<int>(box.shape(1)),
                           static_cast<int>(box.shape(2)), stride);
}

template <class T>
void up_forward(const py::array& z, const py::array& box, const py::array& b, const py::array& out, int stride,
                const py::object& slope, tk::Path path) {
  const tk::UpConvShape s = up_shape(z, box, stride);
  const T* zp = buffer<T>(z, "up_conv: z", {s.n, s.j, s.fi}, false);
  const T* wp = buffer<T>(box, "up_conv: box", {s.fi, s.fo, s.m}, false);
  const T* bp = buffer<T>(b, "up_conv: bias", {s.fo}, false);
  T* op = buffer<T>(out, "up_conv: out", {s.n, s.l, s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = slope_of<T>(slope);
  py::gil_scoped_release release;
  tk::up_conv_forward(zp, wp, bp, op, s, hs, sl, path);
}

template <class T>
void up_backward(const py::array& z, const py::array& box, const py::array& out, const py::array& g,
                 const py::object& dz, const py::array& dbox, const py::array& db, int stride, const py::object& slope,
                 tk::Path path) {
  const tk::UpConvShape s = up_shape(z, box, stride);
  const T* zp = buffer<T>(z, "up_conv: z", {s.n, s.j, s.fi}, false);
  const T* wp = buffer<T>(box, "up_conv: box", {s.fi, s.fo, s.m}, false);
  const T* op = buffer<T>(out, "up_conv: out", {s.n, s.l, s.fo}, false);
  const T* gp = buffer<T>(g, "up_conv: grad", {s.n, s.l, s.fo}, false);
  T* dzp = dz.is_none() ? nullptr : buffer<T>(dz.cast<py::array>(), "up_conv: dz", {s.n, s.j, s.fi}, true);
  T* dwp = buffer<T>(dbox, "up_conv: dbox", {s.fi, s.fo, s.m}, true);
  T* dbp = buffer<T>(db, "up_conv: db", {s.fo}, true);
  const bool hs = !slope.is_none();
  const T sl = slope_of<T>(slope);
  py::gil_scoped_release release;
  tk::up_conv_backward(zp, wp, op, gp, dzp, dwp, dbp, s, hs, sl, path);
}

bool is_f64(const py::array& x) { return x.dtype().is(py::dtype::of<double>()); }

std::vector<std::string> names(const std::vector<tk::Path>& ps) {
  std::vector<std::string> out;
  for (tk::Path p : ps) out.emplace_back(tk::path_name(p));
  return out;
}

}  // namespace

PYBIND11_MODULE(_kernels, m) {
  m.doc() = "gaitcast training kernels: fused conv + max-pool, batch norm, upsample + transposed conv";
  using Opt = std::optional<std::string>;
  m.def("active_path", [] { return std::string(tk::path_name(tk::active_path())); },
        "The process's kernel path: GAITCAST_TRAIN_KERNELS (avx512|avx2|portable|auto) or the CPU's best; "
        "raises RuntimeError when the forced path cannot run on this CPU");
  m.def("supported_paths", [] { return names(tk::supported_paths()); },
        "The vectorised paths this CPU can run, fastest first");
  m.def("path_from_env", [](const Opt& v) { return std::string(tk::path_name(tk::path_from_env(v ? v->c_str() : nullptr))); },
        py::arg("value"), "The path a GAITCAST_TRAIN_KERNELS value selects (None = unset), or the error it raises");
  m.def("cpu_model", &tk::cpu_model, "The CPU model name (/proc/cpuinfo)");
  m.def("conv_pool_forward",
        [](const py::array& x, const py::array& w, const py::array& b, const py::array& out, const py::array& arg,
           long j, int p, const py::object& slope, const Opt& path) {
          const tk::Path pp = path_of(path);
          if (is_f64(x)) conv_forward<double>(x, w, b, out, arg, j, p, slope, pp);
          else conv_forward<float>(x, w, b, out, arg, j, p, slope, pp);
        },
        py::arg("x"), py::arg("weight"), py::arg("bias"), py::arg("out"), py::arg("arg"), py::arg("pooled"),
        py::arg("pool"), py::arg("slope"), py::arg("path") = py::none(),
        "Fused conv (weight (F_out, F_in, K), no padding) + max-pool (P) + bias + LeakyReLU(slope or None) on "
        "channels-last x (N, T, F_in): fills out (N, J, F_out) and arg (uint8, the max's phase)");
  m.def("conv_pool_backward",
        [](const py::array& x, const py::array& w, const py::array& out, const py::array& arg, const py::array& g,
           const py::object& dx, const py::array& dw, const py::array& db, int p, const py::object& slope,
           const Opt& path) {
          const tk::Path pp = path_of(path);
          if (is_f64(x)) conv_backward<double>(x, w, out, arg, g, dx, dw, db, p, slope, pp);
          else conv_backward<float>(x, w, out, arg, g, dx, dw, db, p, slope, pp);
        },
        py::arg("x"), py::arg("weight"), py::arg("out"), py::arg("arg"), py::arg("grad"), py::arg("dx"),
        py::arg("dw"), py::arg("db"), py::arg("pool"), py::arg("slope"), py::arg("path") = py::none(),
        "Backward of conv_pool_forward: fills dx (or None), dw and db from grad = dL/dout");
  m.def("batch_norm_forward",
        [](const py::array& x, const py::array& w, const py::array& b, const py::array& y, const py::array& mean,
           const py::array& invstd, double eps, const Opt& path) {
          const tk::Path pp = path_of(path);
          if (is_f64(x)) bn_forward<double>(x, w, b, y, mean, invstd, eps, pp);
          else bn_forward<float>(x, w, b, y, mean, invstd, eps, pp);
        },
        py::arg("x"), py::arg("weight"), py::arg("bias"), py::arg("out"), py::arg("mean"), py::arg("invstd"),
        py::arg("eps"), py::arg("path") = py::none(),
        "Training-mode batch norm over the rows of x (rows, C): fills out and the batch's mean and 1/std "
        "(float64, biased variance)");
  m.def("batch_norm_backward",
        [](const py::array& x, const py::array& g, const py::array& w, const py::array& mean, const py::array& invstd,
           const py::object& dx, const py::array& dw, const py::array& db, const Opt& path) {
          const tk::Path pp = path_of(path);
          if (is_f64(x)) bn_backward<double>(x, g, w, mean, invstd, dx, dw, db, pp);
          else bn_backward<float>(x, g, w, mean, invstd, dx, dw, db, pp);
        },
        py::arg("x"), py::arg("grad"), py::arg("weight"), py::arg("mean"), py::arg("invstd"), py::arg("dx"),
        py::arg("dweight"), py::arg("dbias"), py::arg("path") = py::none(),
        "Backward of batch_norm_forward: fills dx (or None), dweight, dbias");
  m.def("up_conv_forward",
        [](const py::array& z, const py::array& box, const py::array& b, const py::array& out, int stride,
           const py::object& slope, const Opt& path) {
          const tk::Path pp = path_of(path);
          if (is_f64(z)) up_forward<double>(z, box, b, out, stride, slope, pp);
          else up_forward<float>(z, box, b, out, stride, slope, pp);
        },
        py::arg("z"), py::arg("box"), py::arg("bias"), py::arg("out"), py::arg("stride"), py::arg("slope"),
        py::arg("path") = py::none(),
        "Stride-S transposed conv with kernel box (F_in, F_out, M) + bias + LeakyReLU(slope or None) on "
        "channels-last z (N, J, F_in): fills out (N, (J - 1) * S + M, F_out)");
  m.def("up_conv_backward",
        [](const py::array& z, const py::array& box, const py::array& out, const py::array& g, const py::object& dz,
           const py::array& dbox, const py::array& db, int stride, const py::object& slope, const Opt& path) {
          const tk::Path pp = path_of(path);
          if (is_f64(z)) up_backward<double>(z, box, out, g, dz, dbox, db, stride, slope, pp);
          else up_backward<float>(z, box, out, g, dz, dbox, db, stride, slope, pp);
        },
        py::arg("z"), py::arg("box"), py::arg("out"), py::arg("grad"), py::arg("dz"), py::arg("dbox"), py::arg("db"),
        py::arg("stride"), py::arg("slope"), py::arg("path") = py::none(),
        "Backward of up_conv_forward: fills dz (or None), dbox and db from grad = dL/dout");
}
