// The check before the first ENABLE that `gaitcast run` makes (python/gaitcast/online/preflight.py,
// write_limits): on UART the bundle's joint and rate limits reach the device (SET_CONFIG in IDLE),
// are read back (GET_CONFIG), and any field that differs refuses the session, named. So device and
// host agree on the limits. CAN has no configuration frame: the bundle's limits go to the link,
// which applies them host-side, and the motor's position range (through gear ratio and offset) must
// cover them; the joint's measured angle must lie inside them (ENABLE margin, gaitcast.limits).
#pragma once

#include <cstdint>

#include "gaitcast/safety.hpp"
#include "can_link.hpp"
#include "uart_link.hpp"

namespace gaitcast::rt {

// Throws std::runtime_error naming the fields that differ (or the device's refusal).
void write_limits(UartLink& link, const gaitcast::SafetyLimits& limits, std::uint16_t watchdog_ms = 150);
void write_limits(CanLink& link, const gaitcast::SafetyLimits& limits, std::uint16_t watchdog_ms = 150);

}  // namespace gaitcast::rt
