#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "gaitcast/ort_session.hpp"

namespace py = pybind11;
using namespace gaitcast::ort;

void bind_ort(py::module_& m) {
  m.def("disable_telemetry_env", &disable_telemetry_env,
        "Set ORT_DISABLE_TELEMETRY=1 unless already set (done before every library load)");
  py::class_<Library, std::shared_ptr<Library>>(m, "Library")
      .def_static("load", &Library::load, py::arg("path") = "")
      .def_property_readonly("path", &Library::path)
      .def_property_readonly("version", &Library::version);
  py::class_<Session>(m, "Session")
      .def(py::init<std::shared_ptr<Library>, const std::string&, const std::vector<std::vector<int64_t>>&>(),
           py::arg("library"), py::arg("model_path"), py::arg("input_shapes"))
      .def("run",
           [](Session& s, const std::vector<py::array_t<float, py::array::c_style | py::array::forcecast>>& inputs) {
             if (inputs.size() != s.input_count())
               throw py::value_error("expected " + std::to_string(s.input_count()) + " inputs");
             for (std::size_t i = 0; i < inputs.size(); ++i) {
               if (static_cast<std::size_t>(inputs[i].size()) != s.input_size(i))
                 throw py::value_error("input '" + s.input_name(i) + "' needs " + std::to_string(s.input_size(i)) + " values");
               std::copy(inputs[i].data(), inputs[i].data() + inputs[i].size(), s.input(i));
             }
             s.run();
             std::vector<py::array_t<float>> out;
             for (std::size_t i = 0; i < s.output_count(); ++i) {
               py::array_t<float> a(s.output_shape(i));
               std::copy(s.output(i), s.output(i) + s.output_size(i), a.mutable_data());
               out.push_back(a);
             }
             return out;
           })
      .def_property_readonly("input_names", [](const Session& s) {
        std::vector<std::string> v;
        for (std::size_t i = 0; i < s.input_count(); ++i) v.push_back(s.input_name(i));
        return v;
      })
      .def_property_readonly("output_names", [](const Session& s) {
        std::vector<std::string> v;
        for (std::size_t i = 0; i < s.output_count(); ++i) v.push_back(s.output_name(i));
        return v;
      });
}
