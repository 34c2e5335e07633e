// ONNX Runtime, loaded at run time by path (dlopen + OrtGetApiBase), never linked: one build works
// with the PyPI wheel's library, a system library or an embedded board's own build
// (docs/architecture.md). RAII around every handle.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#ifndef ORT_API_MANUAL_INIT
#define ORT_API_MANUAL_INIT
#endif
#include <onnxruntime_cxx_api.h>

namespace gaitcast::ort {

// Sets ORT_DISABLE_TELEMETRY=1 unless the user already set it. Called before the library loads.
void disable_telemetry_env();

// The process's ONNX Runtime library. The C++ API keeps one global API pointer, so the library is
// loaded once per process; asking for another path afterwards is an error.
class Library {
 public:
  // path: a libonnxruntime file; "" resolves GAITCAST_ORT_LIBRARY, then the dynamic loader's
  // search for libonnxruntime.so.1 (system or rpath).
  static std::shared_ptr<Library> load(const std::string& path = "");
  ~Library();
  Library(const Library&) = delete;
  Library& operator=(const Library&) = delete;

  const std::string& path() const { return path_; }
  const std::string& version() const { return version_; }
  Ort::Env& env() { return *env_; }

 private:
  Library(void* handle, std::string path);
  void* handle_;
  std::string path_;
  std::string version_;
  std::unique_ptr<Ort::Env> env_;
};

struct SessionConfig {
  int intra_op_threads = 1;
  bool allow_spinning = false;
  GraphOptimizationLevel optimization = ORT_ENABLE_ALL;
  // false: "session.disable_prepacking". For float32 batch-1 Gemms MLAS's unpacked path streams the
  // weights faster (measured, docs/bundle.md "Speed"); MatMulNBits needs its prepacked layout.
  bool prepack_weights = true;
};

// One model with float32 inputs/outputs of fixed shapes, its tensors allocated and bound once, so
// run() allocates nothing.
class Session {
 public:
  // input_shapes: one shape per model input (dynamic dims of the model must be given here).
  Session(std::shared_ptr<Library> lib, const std::string& model_path,
          const std::vector<std::vector<int64_t>>& input_shapes, const SessionConfig& cfg = {});

  std::size_t input_count() const { return inputs_.size(); }
  std::size_t output_count() const { return outputs_.size(); }
  const std::string& input_name(std::size_t i) const { return input_names_.at(i); }
  const std::string& output_name(std::size_t i) const { return output_names_.at(i); }
  const std::vector<int64_t>& input_shape(std::size_t i) const { return input_shapes_.at(i); }
  const std::vector<int64_t>& output_shape(std::size_t i) const { return output_shapes_.at(i); }
  float* input(std::size_t i) { return input_buf_.at(i).data(); }
  const float* output(std::size_t i) const { return output_buf_.at(i).data(); }
  std::size_t input_size(std::size_t i) const { return input_buf_.at(i).size(); }
  std::size_t output_size(std::size_t i) const { return output_buf_.at(i).size(); }

  void run();

 private:
  std::shared_ptr<Library> lib_;
  std::unique_ptr<Ort::Session> session_;
  std::unique_ptr<Ort::IoBinding> binding_;
  Ort::RunOptions run_options_;
  std::vector<std::string> input_names_, output_names_;
  std::vector<std::vector<int64_t>> input_shapes_, output_shapes_;
  std::vector<std::vector<float>> input_buf_, output_buf_;
  std::vector<Ort::Value> inputs_, outputs_;
};

}  // namespace gaitcast::ort
