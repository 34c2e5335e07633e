// gaitcast._core: thin pybind11 layer over the C++ core; each part binds in its own file.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_dsp(py::module_& m);
void bind_ort(py::module_& m);
void bind_runtime(py::module_& m);
void bind_safety_quality(py::module_& m);
void bind_train(py::module_& m);

PYBIND11_MODULE(_core, m) {
  m.doc() = "gaitcast C++ core: streaming sEMG preprocessing, ONNX Runtime loader";
  auto dsp = m.def_submodule("dsp", "Streaming sEMG filter chain");
  bind_dsp(dsp);
  auto ort = m.def_submodule("ort", "ONNX Runtime loaded at run time");
  bind_ort(ort);
  auto runtime = m.def_submodule("runtime", "The real-time predictor over a model bundle");
  bind_runtime(runtime);
  bind_safety_quality(runtime);
  auto train = m.def_submodule("train", "Fused conv + max-pool training kernels");
  bind_train(train);
}
