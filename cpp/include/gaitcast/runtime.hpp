// The real-time predictor: raw sEMG samples in, one safe knee angle per stride boundary out.
//
// Per boundary: timing predictor -> mask slice at its phases -> activation filter -> main model ->
// angle = mu * G + sigma -> safety. Everything is allocated in the constructor; process() allocates
// nothing once `out` has the capacity for a block's predictions (tests/test_runtime_alloc.cpp).
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "gaitcast/bundle.hpp"
#include "gaitcast/emg_preprocessor.hpp"
#include "gaitcast/latency_histogram.hpp"
#include "gaitcast/mask_slice.hpp"
#include "gaitcast/ort_session.hpp"
#include "gaitcast/prediction.hpp"
#include "gaitcast/safety.hpp"
#include "gaitcast/sample_quality.hpp"
#include "gaitcast/window_ring.hpp"

namespace gaitcast {

// Metadata of a block's first sample, when the source has it (see SampleQuality::continuity).
struct BlockMeta {
  const std::uint64_t* first_counter = nullptr;
  const double* first_time_s = nullptr;
};

struct RuntimeCounters {
  std::uint64_t samples = 0, predictions = 0, held = 0, clamped = 0, rate_limited = 0, nonfinite_outputs = 0;
};

struct StageHistograms {
  LatencyHistogram filter, timing, masking, model, safety, total, cpu;
  void record(const StageTimes& t);
  void reset();
};

class Runtime {
 public:
  using Clock = std::chrono::steady_clock;  // CLOCK_MONOTONIC

  // Builds everything from a loaded (checked) bundle; throws BundleError when a model does not
  // fit the manifest (names, shapes). Either fully built or not at all.
  Runtime(Bundle bundle, std::shared_ptr<ort::Library> lib, const ort::SessionConfig& cfg = {});
  // load_bundle(dir) + the library from GAITCAST_ORT_LIBRARY / the dynamic loader.
  static std::unique_ptr<Runtime> open(const std::string& bundle_dir, const std::string& ort_library = "",
                                       const ort::SessionConfig& cfg = {});

  const Bundle& bundle() const { return bundle_; }
  int channels() const { return C_; }
  int window_length() const { return L_; }
  int stride() const { return S_; }
  // Most predictions one call with n samples can return (to size `out`).
  std::size_t max_predictions(std::size_t n) const { return n / static_cast<std::size_t>(S_) + 1; }

  // n raw samples, row-major n x C float32. Clears `out`, then appends one prediction per stride
  // boundary crossed (window ends at L-1, L-1+S, ... counted in samples received). Returns the count.
  std::size_t process(const float* rows, std::size_t n, std::vector<Prediction>& out, const BlockMeta& meta = {});

  // Back to the state right after construction (filters, window, safety, quality, counters, stats).
  void reset();
  // The joint's measured angle: the next safe angle is rate limited from it (thread-safe; the
  // online session calls it at ENABLE while the loop runs).
  void seed_safety(double angle_deg) { safety_.seed(angle_deg); }

  std::uint64_t samples_seen() const { return samples_seen_; }
  const RuntimeCounters& counters() const { return counters_; }
  const StageHistograms& histograms() const { return hist_; }
  void reset_histograms() { hist_.reset(); }
  const SampleQuality& quality() const { return quality_; }

  // The last hop's tensors, channels-first (C x L): the preprocessed window and the model input.
  const float* last_window() const { return window_buf_.data(); }
  const float* last_model_input() const { return model_->input(0); }

 private:
  void predict(Prediction& p);

  Bundle bundle_;
  int C_, L_, S_;
  EmgPreprocessor pre_;
  SampleQuality quality_;
  WindowRing ring_;
  std::optional<ActivationMask> mask_;
  SafetyFilter safety_;
  std::unique_ptr<ort::Session> timing_, model_;
  std::size_t phase_out_ = 0, pattern_out_ = 0, amplitude_out_ = 0, angle_out_ = 0;
  std::vector<float> scratch_;     // preprocessed chunk, kChunk x C
  std::vector<float> window_buf_;  // C x L
  std::vector<float> slice_buf_;   // C x L
  std::uint64_t samples_seen_ = 0;
  std::uint64_t next_boundary_;    // sample index of the next window end
  std::int64_t pending_filter_ns_ = 0, pending_filter_cpu_ns_ = 0;
  RuntimeCounters counters_;
  StageHistograms hist_;
};

// The instruction set gaitcast's own runtime code was compiled for (the compiler's predefined
// macros): it has no run-time dispatch of its own; the models' kernels are ONNX Runtime's.
std::string compiled_isa();

}  // namespace gaitcast
