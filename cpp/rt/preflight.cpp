#include "preflight.hpp"

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "gc_firmware.h"

namespace gaitcast::rt {

namespace {

constexpr double kTol = 0.005;  // the wire's rounding (0.01 deg), as Limits.agrees_with

std::string differing(double wd, double lo, double hi, double rate, const gaitcast::SafetyLimits& limits,
                      double watchdog_ms) {
  std::string bad;
  auto check = [&](const char* name, double device, double bundle) {
    if (std::fabs(device - bundle) <= kTol) return;
    char b[128];
    std::snprintf(b, sizeof b, "%s%s (device %g, bundle %g)", bad.empty() ? "" : ", ", name, device, bundle);
    bad += b;
  };
  check("min_angle", lo, limits.min_angle_deg);
  check("max_angle", hi, limits.max_angle_deg);
  check("max_rate", rate, limits.max_rate_deg_s);
  check("watchdog_ms", wd, watchdog_ms);
  return bad;
}

}  // namespace

void write_limits(CanLink& link, const gaitcast::SafetyLimits& limits, std::uint16_t watchdog_ms) {
  // gaitcast run's preflight on CAN (online/preflight.py): the host holds the limits; the motor's
  // reachable positions must cover them; the measured angle must lie inside them.
  link.set_limits(watchdog_ms, limits.min_angle_deg, limits.max_angle_deg, limits.max_rate_deg_s);
  const std::string bad = differing(link.watchdog_ms(), link.min_deg(), link.max_deg(), link.max_rate_dps(), limits,
                                    watchdog_ms);
  if (!bad.empty()) throw std::runtime_error("the CAN link did not take the bundle's limits: " + bad);
  const auto [lo, hi] = link.motor_knee_range();
  char b[400];
  if (lo > limits.min_angle_deg || hi < limits.max_angle_deg) {
    std::snprintf(b, sizeof b,
                  "the motor's position range maps to knee %.1f..%.1f deg with this gear_ratio and offset_rad, "
                  "which does not cover the limits %g..%g deg: check the motor model, gear_ratio and offset_rad "
                  "(gaitcast zero)",
                  lo, hi, limits.min_angle_deg, limits.max_angle_deg);
    throw std::runtime_error(b);
  }
  const auto angle = link.last_measured_deg();
  if (!angle) return;  // no reply carried a position: ENABLE checks it (the firmware's rule)
  const double margin = GC_ENABLE_MARGIN_CDEG / 100.0;
  if (!std::isfinite(*angle))
    throw std::runtime_error("the first measured angle is not finite: the encoder reading is broken; check the "
                             "sensor and its cable");
  if (*angle >= limits.min_angle_deg - margin && *angle <= limits.max_angle_deg + margin) return;
  std::string hint;
  const double turn = link.gear_turn_deg();
  for (int k = 1; k <= 20 && hint.empty(); ++k)
    for (int sgn : {1, -1}) {
      const double a = *angle - sgn * k * turn;
      if (a >= limits.min_angle_deg && a <= limits.max_angle_deg) {
        std::snprintf(b, sizeof b, " It is %+d turn(s) of the motor (%g deg of knee each) away from an angle inside "
                      "the limits: the output was probably moved while unpowered.", sgn * k, turn);
        hint = b;
        break;
      }
    }
  std::snprintf(b, sizeof b, "the joint's first measured angle %.1f deg lies outside the limits %g..%g deg; "
                "nothing was enabled.", *angle, limits.min_angle_deg, limits.max_angle_deg);
  throw std::runtime_error(b + hint + " Check the zero position (gaitcast zero) and that the leg is inside the "
                           "orthosis's range, then start again");
}

void write_limits(UartLink& link, const gaitcast::SafetyLimits& limits, std::uint16_t watchdog_ms) {
  // SET_CONFIG is taken in IDLE only (docs/protocol.md §2): leave ACTIVE, or SAFE/FAULT, first.
  const DeviceStatus st = link.get_status();
  if (st.state == 1) link.disable();
  else if (st.state >= 2) link.clear_faults();
  const gc_host_config_t back = link.write_config(watchdog_ms, limits.min_angle_deg, limits.max_angle_deg,
                                                  limits.max_rate_deg_s);
  const std::string bad = differing(back.watchdog_ms, back.min_angle_deg, back.max_angle_deg, back.max_rate_dps,
                                    limits, watchdog_ms);
  if (!bad.empty())
    throw std::runtime_error("the device did not take the bundle's limits: " + bad +
                             " differ after SET_CONFIG; check the device's firmware (its hard bounds) and do "
                             "not enable until GET_CONFIG reads back the bundle's limits");
}

}  // namespace gaitcast::rt
