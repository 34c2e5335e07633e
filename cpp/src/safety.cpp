#include "gaitcast/safety.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "gaitcast/prediction.hpp"

namespace gaitcast {

SafetyFilter::SafetyFilter(const SafetyLimits& limits, double dt_s) : limits_(limits) {
  if (!std::isfinite(limits.min_angle_deg) || !std::isfinite(limits.max_angle_deg) ||
      !(limits.min_angle_deg < limits.max_angle_deg))
    throw std::invalid_argument("safety: joint limits must be finite with min < max, got [" +
                                std::to_string(limits.min_angle_deg) + ", " +
                                std::to_string(limits.max_angle_deg) + "] deg");
  if (!std::isfinite(limits.max_rate_deg_s))
    throw std::invalid_argument("safety: max_rate_deg_s must be finite (<= 0 disables it)");
  if (!(dt_s > 0) || !std::isfinite(dt_s))
    throw std::invalid_argument("safety: the output period must be > 0 s, got " + std::to_string(dt_s));
  if (!std::isfinite(limits.hold_angle_deg))
    throw std::invalid_argument("safety: hold_angle_deg must be finite");
  max_step_ = limits.max_rate_deg_s > 0 ? limits.max_rate_deg_s * dt_s : 0.0;
  reset();
}

void SafetyFilter::reset() {
  last_ = std::clamp(limits_.hold_angle_deg, limits_.min_angle_deg, limits_.max_angle_deg);
  have_last_ = false;
  seed_pending_.store(false, std::memory_order_relaxed);
}

void SafetyFilter::seed(double angle_deg) {
  if (!std::isfinite(angle_deg))
    throw std::invalid_argument("safety: seed angle must be finite, got " + std::to_string(angle_deg));
  seed_.store(angle_deg, std::memory_order_relaxed);
  seed_pending_.store(true, std::memory_order_release);
}

float SafetyFilter::apply(double angle, bool hold, std::uint32_t& f) {
  if (seed_pending_.exchange(false, std::memory_order_acquire)) {
    last_ = std::clamp(seed_.load(std::memory_order_relaxed), limits_.min_angle_deg, limits_.max_angle_deg);
    have_last_ = true;  // a held output is the joint's own angle, the next one is rate limited
  }
  if (!std::isfinite(angle)) {
    f |= flags::kNonFiniteOutput | flags::kHeld;
    return static_cast<float>(last_);
  }
  if (hold) {
    f |= flags::kHeld;
    return static_cast<float>(last_);
  }
  double a = angle;
  if (a < limits_.min_angle_deg || a > limits_.max_angle_deg) {
    a = std::clamp(a, limits_.min_angle_deg, limits_.max_angle_deg);
    f |= flags::kClamped;
  }
  // Unseeded, the first safe angle after start-up is not rate limited against the arbitrary hold
  // angle; seed() gives it the joint's real angle to start from.
  if (max_step_ > 0 && have_last_) {
    if (a > last_ + max_step_) {
      a = last_ + max_step_;
      f |= flags::kRateLimited;
    } else if (a < last_ - max_step_) {
      a = last_ - max_step_;
      f |= flags::kRateLimited;
    }
  }
  last_ = a;
  have_last_ = true;
  return static_cast<float>(a);
}

}  // namespace gaitcast
