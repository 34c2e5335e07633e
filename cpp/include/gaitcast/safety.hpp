// The last line before the actuator: joint limits and a rate limit as data, and a non-finite model
// output never reaches the joint (the last safe angle is held and the prediction flagged).
#pragma once

#include <atomic>
#include <cstdint>

namespace gaitcast {

// Defaults: gaitcast.limits.DEFAULT_LIMITS (a bundle always carries its own).
struct SafetyLimits {
  double min_angle_deg = -5.0;
  double max_angle_deg = 120.0;
  double max_rate_deg_s = 600.0;  // <= 0 disables the rate limit
  double hold_angle_deg = 0.0;    // held before any safe angle exists (clamped to the limits)
};

class SafetyFilter {
 public:
  // dt_s: time between consecutive outputs (the stride). Throws std::invalid_argument on bad limits.
  SafetyFilter(const SafetyLimits& limits, double dt_s);

  const SafetyLimits& limits() const { return limits_; }
  // The angle that goes out; `flags` gets kClamped / kRateLimited / kNonFiniteOutput / kHeld.
  // hold: input quality says the window is not trustworthy, output the last safe angle.
  float apply(double angle_deg, bool hold, std::uint32_t& flags);
  double last_safe() const { return last_; }
  void reset();
  // The joint's measured angle (e.g. the device's, at ENABLE): the next apply() rate-limits from it
  // (clamped to the joint limits) instead of passing its first angle through. Safe to call from
  // another thread while apply() runs: it is picked up at the start of the next apply().
  void seed(double angle_deg);

 private:
  SafetyLimits limits_;
  double max_step_;
  double last_;
  bool have_last_ = false;
  std::atomic<double> seed_{0.0};
  std::atomic<bool> seed_pending_{false};
};

}  // namespace gaitcast
