// Host time for latency bookkeeping: CLOCK_MONOTONIC in integer microseconds, the clock the
// simulator stamps TELEMETRY with (modulo 2^32), as python/gaitcast/online/clock.py.
#pragma once

#include <cstdint>
#include <ctime>

namespace gaitcast::rt {

inline std::int64_t now_us() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000 + ts.tv_nsec / 1000;
}

// The full host-clock value of a 32-bit device time within +-35 min of near_host_us.
inline std::int64_t unwrap32(std::uint32_t device_us, std::int64_t near_host_us) {
  const std::int64_t wrap = std::int64_t{1} << 32;
  const std::int64_t low = ((near_host_us % wrap) + wrap) % wrap;
  std::int64_t delta = ((static_cast<std::int64_t>(device_us) - low + wrap / 2) % wrap + wrap) % wrap - wrap / 2;
  return near_host_us + delta;
}

// Signed difference of two 32-bit times (later - earlier), wrap-safe.
inline std::int32_t wrap_diff_us(std::uint32_t later, std::uint32_t earlier) {
  return static_cast<std::int32_t>(later - earlier);
}

// Sleeps to an absolute CLOCK_MONOTONIC deadline (no drift from sleep overshoot).
inline void sleep_until_us(std::int64_t deadline_us) {
  timespec ts{static_cast<time_t>(deadline_us / 1000000), static_cast<long>((deadline_us % 1000000) * 1000)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
  }
}

}  // namespace gaitcast::rt
