#include "preflight.hpp"

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace gaitcast::rt {

void write_limits(UartLink& link, const gaitcast::SafetyLimits& limits, std::uint16_t watchdog_ms) {
  // SET_CONFIG is taken in IDLE only (docs/protocol.md §2): leave ACTIVE, or SAFE/FAULT, first.
  const DeviceStatus st = link.get_status();
  if (st.state == 1) link.disable();
  else if (st.state >= 2) link.clear_faults();
  const gc_host_config_t back = link.write_config(watchdog_ms, limits.min_angle_deg, limits.max_angle_deg,
                                                  limits.max_rate_deg_s);
  constexpr double tol = 0.005;  // the wire's rounding (0.01 deg), as Limits.agrees_with
  std::string bad;
  auto check = [&](const char* name, double device, double bundle) {
    if (std::fabs(device - bundle) <= tol) return;
    char b[128];
    std::snprintf(b, sizeof b, "%s%s (device %g, bundle %g)", bad.empty() ? "" : ", ", name, device, bundle);
    bad += b;
  };
  check("min_angle", back.min_angle_deg, limits.min_angle_deg);
  check("max_angle", back.max_angle_deg, limits.max_angle_deg);
  check("max_rate", back.max_rate_dps, limits.max_rate_deg_s);
  check("watchdog_ms", back.watchdog_ms, watchdog_ms);
  if (!bad.empty())
    throw std::runtime_error("the device did not take the bundle's limits: " + bad +
                             " differ after SET_CONFIG; check the device's firmware (its hard bounds) and do "
                             "not enable until GET_CONFIG reads back the bundle's limits");
}

}  // namespace gaitcast::rt
