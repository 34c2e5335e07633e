#include "gaitcast/ort_session.hpp"

#include <dlfcn.h>

#include <cstdlib>
#include <mutex>
#include <stdexcept>

namespace gaitcast::ort {

namespace {
std::mutex g_mutex;
std::weak_ptr<Library> g_library;
std::string g_loaded_path;

std::size_t element_count(const std::vector<int64_t>& shape) {
  std::size_t n = 1;
  for (int64_t d : shape) {
    if (d <= 0) throw std::invalid_argument("ort::Session: every dimension must be fixed and > 0");
    n *= static_cast<std::size_t>(d);
  }
  return n;
}

std::string shape_str(const std::vector<int64_t>& s) {
  std::string r = "[";
  for (std::size_t i = 0; i < s.size(); ++i) r += (i ? ", " : "") + std::to_string(s[i]);
  return r + "]";
}
}  // namespace

void disable_telemetry_env() { ::setenv("ORT_DISABLE_TELEMETRY", "1", /*overwrite=*/0); }

std::shared_ptr<Library> Library::load(const std::string& requested) {
  std::lock_guard<std::mutex> lock(g_mutex);
  std::string path = requested;
  if (path.empty()) {
    const char* env = std::getenv("GAITCAST_ORT_LIBRARY");
    path = (env && *env) ? env : "libonnxruntime.so.1";
  }
  if (auto lib = g_library.lock()) {
    if (path != g_loaded_path)
      throw std::runtime_error("ONNX Runtime is already loaded from " + g_loaded_path +
                               "; one process uses one library (asked for " + path + ")");
    return lib;
  }
  disable_telemetry_env();  // must precede dlopen: the library reads it when it loads
  void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle) {
    const char* err = ::dlerror();
    throw std::runtime_error("cannot load ONNX Runtime from '" + path + "': " + (err ? err : "?") +
                             ". Set GAITCAST_ORT_LIBRARY to a libonnxruntime.so (e.g. the one in the "
                             "onnxruntime wheel: python -c \"import onnxruntime,os;print(os.path.dirname("
                             "onnxruntime.__file__))\"/capi/) or install the system library.");
  }
  using GetApiBase = const OrtApiBase* (*)();
  auto get_base = reinterpret_cast<GetApiBase>(::dlsym(handle, "OrtGetApiBase"));
  const OrtApi* api = get_base ? get_base()->GetApi(ORT_API_VERSION) : nullptr;
  if (!api) {
    ::dlclose(handle);
    throw std::runtime_error("'" + path + "' is not an ONNX Runtime library supporting API version " +
                             std::to_string(ORT_API_VERSION) + " (needs ONNX Runtime >= 1." +
                             std::to_string(ORT_API_VERSION) + ")");
  }
  Ort::InitApi(api);
  std::shared_ptr<Library> lib(new Library(handle, path));
  lib->version_ = get_base()->GetVersionString();
  g_library = lib;
  g_loaded_path = path;
  return lib;
}

Library::Library(void* handle, std::string path) : handle_(handle), path_(std::move(path)) {
  env_ = std::make_unique<Ort::Env>(ORT_LOGGING_LEVEL_WARNING, "gaitcast");
  env_->DisableTelemetryEvents();
}

Library::~Library() {
  env_.reset();
  // The library stays mapped: ONNX Runtime keeps process-wide state (thread pools, atexit hooks)
  // that is not safe to unmap, so dlclose is deliberately not called.
  (void)handle_;
}


Session::Session(std::shared_ptr<Library> lib, const std::string& model_path,
                 const std::vector<std::vector<int64_t>>& input_shapes, const SessionConfig& cfg)
    : lib_(std::move(lib)) {
  Ort::SessionOptions opts;
  opts.SetIntraOpNumThreads(cfg.intra_op_threads);
  opts.SetInterOpNumThreads(1);
  opts.SetExecutionMode(ORT_SEQUENTIAL);
  opts.SetGraphOptimizationLevel(cfg.optimization);
  opts.AddConfigEntry("session.intra_op.allow_spinning", cfg.allow_spinning ? "1" : "0");
  opts.AddConfigEntry("session.inter_op.allow_spinning", cfg.allow_spinning ? "1" : "0");
  opts.AddConfigEntry("session.disable_prepacking", cfg.prepack_weights ? "0" : "1");
  try {
    session_ = std::make_unique<Ort::Session>(lib_->env(), model_path.c_str(), opts);
  } catch (const Ort::Exception& e) {
    throw std::runtime_error("cannot load ONNX model '" + model_path + "': " + e.what());
  }
  Ort::AllocatorWithDefaultOptions alloc;
  const std::size_t n_in = session_->GetInputCount(), n_out = session_->GetOutputCount();
  if (input_shapes.size() != n_in)
    throw std::invalid_argument("model '" + model_path + "' has " + std::to_string(n_in) +
                                " inputs, " + std::to_string(input_shapes.size()) + " shapes given");
  auto mem = Ort::MemoryInfo::CreateCpu(OrtArenaAllocator, OrtMemTypeDefault);
  binding_ = std::make_unique<Ort::IoBinding>(*session_);
  for (std::size_t i = 0; i < n_in; ++i) {
    input_names_.push_back(session_->GetInputNameAllocated(i, alloc).get());
    Ort::TypeInfo type_info = session_->GetInputTypeInfo(i);  // owns what info points into
    auto info = type_info.GetTensorTypeAndShapeInfo();
    if (info.GetElementType() != ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT)
      throw std::invalid_argument("model input '" + input_names_.back() + "' is not float32");
    auto model_shape = info.GetShape();
    const auto& shape = input_shapes[i];
    bool ok = model_shape.size() == shape.size();
    for (std::size_t d = 0; ok && d < shape.size(); ++d) ok = model_shape[d] < 0 || model_shape[d] == shape[d];
    if (!ok)
      throw std::invalid_argument("model input '" + input_names_.back() + "' has shape " +
                                  shape_str(model_shape) + ", asked for " + shape_str(shape));
    input_shapes_.push_back(shape);
    input_buf_.emplace_back(element_count(shape), 0.0f);
    inputs_.push_back(Ort::Value::CreateTensor<float>(mem, input_buf_.back().data(), input_buf_.back().size(),
                                                      shape.data(), shape.size()));
    binding_->BindInput(input_names_.back().c_str(), inputs_.back());
  }
  // Output shapes: resolve dynamic dims by one run on zeros, then bind fixed buffers.
  for (std::size_t i = 0; i < n_out; ++i) {
    output_names_.push_back(session_->GetOutputNameAllocated(i, alloc).get());
    binding_->BindOutput(output_names_.back().c_str(), mem);
  }
  session_->Run(run_options_, *binding_);
  auto probe = binding_->GetOutputValues();
  binding_->ClearBoundOutputs();
  for (std::size_t i = 0; i < n_out; ++i) {
    auto info = probe[i].GetTensorTypeAndShapeInfo();
    if (info.GetElementType() != ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT)
      throw std::invalid_argument("model output '" + output_names_[i] + "' is not float32");
    output_shapes_.push_back(info.GetShape());
    output_buf_.emplace_back(element_count(output_shapes_.back()), 0.0f);
    outputs_.push_back(Ort::Value::CreateTensor<float>(mem, output_buf_.back().data(), output_buf_.back().size(),
                                                       output_shapes_.back().data(), output_shapes_.back().size()));
    binding_->BindOutput(output_names_[i].c_str(), outputs_.back());
  }
}

void Session::run() { session_->Run(run_options_, *binding_); }

}  // namespace gaitcast::ort
