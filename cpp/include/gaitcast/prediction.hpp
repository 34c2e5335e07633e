// What the runtime returns for every stride boundary, and the flags that qualify it.
#pragma once

#include <cstdint>

namespace gaitcast {

namespace flags {
// Output safety (docs/bundle.md, "Safety").
constexpr std::uint32_t kClamped = 1u << 0;          // angle clamped to the joint limits
constexpr std::uint32_t kRateLimited = 1u << 1;      // change limited to max_rate * stride
constexpr std::uint32_t kNonFiniteOutput = 1u << 2;  // a model output was NaN/inf: last safe angle held
constexpr std::uint32_t kHeld = 1u << 3;             // the output is the held last safe angle
// Input quality, for the samples received since the previous prediction.
constexpr std::uint32_t kNonFiniteInput = 1u << 4;   // a NaN/inf sample (repaired before the filter)
constexpr std::uint32_t kFlat = 1u << 5;             // a channel did not change for flat_s seconds
constexpr std::uint32_t kSaturated = 1u << 6;        // a sample at or beyond the saturation level
constexpr std::uint32_t kGap = 1u << 7;              // a sample-counter or timestamp gap
constexpr std::uint32_t kInputBad = kNonFiniteInput | kFlat | kSaturated | kGap;
}  // namespace flags

// Stage timings of one hop, nanoseconds on the monotonic clock.
struct StageTimes {
  std::int64_t filter_ns = 0;   // preprocessing of the samples of this hop
  std::int64_t timing_ns = 0;   // timing predictor
  std::int64_t masking_ns = 0;  // mask slice + activation filter
  std::int64_t model_ns = 0;    // main model
  std::int64_t safety_ns = 0;   // angle reconstruction + safety
  std::int64_t total_ns = 0;    // sum of the above
  // Thread CPU time of the same work (CLOCK_THREAD_CPUTIME_ID): what the hop costs without the time
  // the thread was preempted, so it is comparable across loaded and quiet machines.
  std::int64_t cpu_ns = 0;
};

struct Prediction {
  std::int64_t sample_index = 0;  // index of the window's last sample (0-based, samples received)
  float angle_deg = 0;            // safe angle sent to the actuator, predicted `horizon` ahead
  float raw_angle_deg = 0;        // the model's angle before safety (NaN when it was not finite)
  float pattern = 0;              // G (NaN for non-decoupled models)
  float mu = 0, sigma = 0;        // amplitude (NaN for non-decoupled models)
  float phase_start = 0, phase_end = 0;  // timing predictor output (NaN without a timing model)
  std::uint32_t flags = 0;
  StageTimes times;
};

}  // namespace gaitcast
