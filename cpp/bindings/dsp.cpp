#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "array_checks.hpp"
#include "gaitcast/emg_preprocessor.hpp"
#include "gaitcast/sos_cascade.hpp"

namespace py = pybind11;
using namespace gaitcast;
using namespace gaitcast::py_checks;

namespace {
SosMatrix to_sos(const py::array& sos) {
  if (sos.ndim() != 2 || sos.shape(1) != 6)
    throw py::value_error("sos: expected shape (sections, 6) in scipy's [b0 b1 b2 a0 a1 a2] layout");
  auto s = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(sos);
  SosMatrix m(s.shape(0), 6);
  for (py::ssize_t i = 0; i < s.shape(0); ++i)
    for (int j = 0; j < 6; ++j) m(i, j) = s.at(i, j);
  return m;
}

template <typename T, typename F>
py::array run_typed(const py::array& x, long channels, F&& fn) {
  auto in = py::array_t<T, py::array::c_style>::ensure(x);
  py::array_t<T> out({x.shape(0), static_cast<py::ssize_t>(channels)});
  const T* src = in.data();
  T* dst = out.mutable_data();
  const std::size_t n = static_cast<std::size_t>(x.shape(0));
  {
    py::gil_scoped_release release;
    fn(src, dst, n);
  }
  return out;
}
}  // namespace

void bind_dsp(py::module_& m) {
  py::class_<SosCascade>(m, "SosCascade", "Streaming multi-channel second-order-section cascade (float64)")
      .def(py::init([](const py::array& sos, int channels) { return SosCascade(to_sos(sos), channels); }),
           py::arg("sos"), py::arg("channels"))
      .def_property_readonly("channels", &SosCascade::channels)
      .def_property_readonly("sections", &SosCascade::sections)
      .def("process",
           [](SosCascade& f, const py::array& x) {
             require_float(x, "SosCascade.process");
             if (!is_f64(x)) throw py::type_error("SosCascade.process: expected dtype float64, got " + std::string(py::str(x.dtype())));
             require_2d(x, f.channels(), "SosCascade.process");
             return run_typed<double>(x, f.channels(), [&](const double* s, double* d, std::size_t n) {
               std::copy(s, s + n * f.channels(), d);
               f.process_inplace(d, n);
             });
           },
           py::arg("x"), "Filter an (n, channels) float64 block, continuing from the previous call")
      .def("reset", &SosCascade::reset);

  py::class_<EmgPreprocessor>(m, "EmgPreprocessor",
                              "repair -> band-pass/notch SOS -> rectify -> z-score, streaming")
      .def(py::init([](const py::array& sos, int channels, std::optional<Eigen::VectorXd> mean,
                       std::optional<Eigen::VectorXd> std) {
             return EmgPreprocessor(to_sos(sos), channels, mean.value_or(Eigen::VectorXd()),
                                    std.value_or(Eigen::VectorXd()));
           }),
           py::arg("sos"), py::arg("channels"), py::arg("mean") = py::none(), py::arg("std") = py::none())
      .def_property_readonly("channels", &EmgPreprocessor::channels)
      .def_property_readonly("has_calibration", &EmgPreprocessor::has_calibration)
      .def_property_readonly("mean", &EmgPreprocessor::mean)
      .def_property_readonly("std", &EmgPreprocessor::stddev)
      .def("set_calibration", &EmgPreprocessor::set_calibration, py::arg("mean"), py::arg("std"))
      .def("process",
           [](EmgPreprocessor& p, const py::array& x) -> py::array {
             require_float(x, "EmgPreprocessor.process");
             require_2d(x, p.channels(), "EmgPreprocessor.process");
             if (is_f32(x))
               return run_typed<float>(x, p.channels(), [&](const float* s, float* d, std::size_t n) { p.process(s, d, n); });
             return run_typed<double>(x, p.channels(), [&](const double* s, double* d, std::size_t n) { p.process(s, d, n); });
           },
           py::arg("x"), "Process an (n, channels) float32/float64 block; returns the same dtype")
      .def("reset", &EmgPreprocessor::reset)
      .def_property_readonly("repaired_flags", [](const EmgPreprocessor& p) {
        std::vector<bool> v(p.repaired_flags().begin(), p.repaired_flags().end());
        return v;
      })
      .def_property_readonly("repaired_counts", [](const EmgPreprocessor& p) { return p.repaired_counts(); })
      .def("clear_flags", &EmgPreprocessor::clear_flags);
}
