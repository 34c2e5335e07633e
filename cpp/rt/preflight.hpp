// The check before the first ENABLE that `gaitcast run` makes (python/gaitcast/online/preflight.py,
// write_limits): on UART the bundle's joint and rate limits reach the device (SET_CONFIG in IDLE),
// are read back (GET_CONFIG), and any field that differs refuses the session, named. So device and
// host agree on the limits. CAN has no configuration frame: its link applies the limits host-side.
#pragma once

#include <cstdint>

#include "gaitcast/safety.hpp"
#include "uart_link.hpp"

namespace gaitcast::rt {

// Throws std::runtime_error naming the fields that differ (or the device's refusal).
void write_limits(UartLink& link, const gaitcast::SafetyLimits& limits, std::uint16_t watchdog_ms = 150);

}  // namespace gaitcast::rt
