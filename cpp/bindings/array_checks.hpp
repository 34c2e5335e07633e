// Strict checks for arrays coming from Python: a wrong dtype or shape is an error naming the
// expected value, never a silent cast.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

namespace gaitcast::py_checks {

namespace py = pybind11;

inline void require_2d(const py::array& a, long channels, const char* what) {
  if (a.ndim() != 2)
    throw py::value_error(std::string(what) + ": expected a 2-D array of shape (n, " +
                          std::to_string(channels) + "), got " + std::to_string(a.ndim()) + " dimensions");
  if (a.shape(1) != channels)
    throw py::value_error(std::string(what) + ": expected " + std::to_string(channels) +
                          " channels (shape (n, " + std::to_string(channels) + ")), got " +
                          std::to_string(a.shape(1)));
}

inline bool is_f32(const py::array& a) { return a.dtype().is(py::dtype::of<float>()); }
inline bool is_f64(const py::array& a) { return a.dtype().is(py::dtype::of<double>()); }

inline void require_float(const py::array& a, const char* what) {
  if (!is_f32(a) && !is_f64(a))
    throw py::type_error(std::string(what) + ": expected dtype float32 or float64, got " +
                         std::string(py::str(a.dtype())));
}

}  // namespace gaitcast::py_checks
