// gaitcast._core.runtime.safety_filter / sample_flags: the runtime's own safety filter and
// bad-sample scan over whole arrays, so offline prediction (gaitcast.predict) runs the same code
// as the online loop instead of a copy of it.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdint>

#include "gaitcast/safety.hpp"
#include "gaitcast/sample_quality.hpp"

namespace py = pybind11;
using namespace gaitcast;

void bind_safety_quality(py::module_& m) {
  m.def(
      "safety_filter",
      [](py::array_t<double, py::array::c_style | py::array::forcecast> angles,
         py::array_t<bool, py::array::c_style | py::array::forcecast> hold, double min_deg, double max_deg,
         double max_rate_deg_s, double hold_angle_deg, double dt_s) {
        if (angles.ndim() != 1 || hold.ndim() != 1 || angles.shape(0) != hold.shape(0))
          throw py::value_error("safety_filter: angles and hold must be 1-D arrays of one length");
        SafetyLimits lim;
        lim.min_angle_deg = min_deg;
        lim.max_angle_deg = max_deg;
        lim.max_rate_deg_s = max_rate_deg_s;
        lim.hold_angle_deg = hold_angle_deg;
        SafetyFilter f(lim, dt_s);
        const auto n = angles.shape(0);
        py::array_t<float> out(n);
        py::array_t<std::uint32_t> flags(n);
        auto a = angles.unchecked<1>();
        auto h = hold.unchecked<1>();
        auto o = out.mutable_unchecked<1>();
        auto fl = flags.mutable_unchecked<1>();
        for (py::ssize_t i = 0; i < n; ++i) {
          std::uint32_t f_i = 0;
          o(i) = f.apply(a(i), h(i), f_i);
          fl(i) = f_i;
        }
        return py::make_tuple(out, flags);
      },
      py::arg("angles"), py::arg("hold"), py::arg("min_angle_deg"), py::arg("max_angle_deg"),
      py::arg("max_rate_deg_s"), py::arg("hold_angle_deg"), py::arg("dt_s"),
      "The runtime's SafetyFilter over consecutive predictions: (angles float32, flags uint32)");
  m.def(
      "sample_flags",
      [](py::array_t<float, py::array::c_style | py::array::forcecast> raw, double fs_hz, int flat_samples,
         double flat_eps, double saturation_abs) {
        if (raw.ndim() != 2) throw py::value_error("sample_flags: raw must have shape (n, channels)");
        QualityConfig cfg;
        cfg.fs_hz = fs_hz;
        cfg.flat_samples = flat_samples;
        cfg.flat_eps = flat_eps;
        cfg.saturation_abs = saturation_abs;
        const auto n = raw.shape(0);
        const int C = static_cast<int>(raw.shape(1));
        SampleQuality q(C, cfg);
        py::array_t<std::uint32_t> flags(n);
        auto fl = flags.mutable_unchecked<1>();
        const float* p = raw.data();
        for (py::ssize_t i = 0; i < n; ++i) {
          q.scan(p + i * C, 1);
          fl(i) = q.take_flags();
        }
        return flags;
      },
      py::arg("raw"), py::arg("fs_hz"), py::arg("flat_samples"), py::arg("flat_eps"), py::arg("saturation_abs"),
      "The runtime's SampleQuality scan, sample by sample: per-sample flags (NONFINITE_INPUT, FLAT, SATURATED)");
}
