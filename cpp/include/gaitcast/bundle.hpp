// A model bundle: a folder with manifest.json and the ONNX files it names (docs/bundle.md).
// load_bundle() reads and checks everything (schema version, every field's type and size, each
// file's size and SHA-256) before anything is built from it, so a runtime never starts half-loaded.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "gaitcast/safety.hpp"
#include "gaitcast/sample_quality.hpp"
#include "gaitcast/sos_cascade.hpp"

namespace gaitcast {

constexpr int kBundleSchemaVersion = 1;

// A bad bundle: the message names the file and the problem.
class BundleError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct BundleModel {
  std::string file;    // name inside the bundle
  std::string path;    // dir/file
  std::string sha256;  // lower-case hex, checked
  std::uint64_t size_bytes = 0;
  std::string input;   // input name ("window")
  std::vector<std::string> outputs;
  bool prepack_weights = true;  // optional "prepack_weights": false turns ONNX Runtime's prepacking off
};

struct Bundle {
  std::string dir;
  int schema_version = 0;
  std::vector<std::string> channels;
  double fs_hz = 0;
  int window_length = 0, stride = 0, horizon = 0;  // samples
  SosMatrix sos;
  Eigen::VectorXd mean, std;
  bool decoupled = true;          // outputs pattern + amplitude (angle = mu * G + sigma), else angle
  bool activation_filter = true;  // model input = window x mask slice / rms(slice)
  bool has_timing = true;
  std::vector<double> mask;       // bins x C, row-major (empty without the activation filter)
  int mask_bins = 0;
  double angle_scale = 1.0, angle_offset = 0.0;  // angle_deg = scale * model angle + offset
  SafetyLimits safety;
  QualityConfig quality;
  BundleModel timing, model;      // timing.file empty when has_timing is false
  std::string precision = "none";  // quantization.kind ("none": float32); precision_choice.chosen agrees
  bool precision_measured = false; // manifest holds a precision_choice (gaitcast export --quantize auto)

  int channel_count() const { return static_cast<int>(channels.size()); }
};

// Throws BundleError.
Bundle load_bundle(const std::string& dir);

}  // namespace gaitcast
