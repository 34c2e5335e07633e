// The fault policy of an online session (python/gaitcast/online/policy.py; docs/online.md,
// "Faults and the safety policy"): the same thresholds and host-side states as `gaitcast run`.
#pragma once

namespace gaitcast::rt {

struct FaultPolicy {
  double stall_s = 0.15;          // three 50 ms periods without a sample
  double hold_max_s = 0.5;        // longest hold of the last target before the safe state
  double silent_s = 0.3;          // no device reply while sending targets
  double reconnect_s = 0.5;       // STATUS probe interval while the device is lost
  double telemetry_wait_s = 0.5;  // a target's reply later than this is logged without one
  double status_every_s = 1.0;    // GET_STATUS while running: the device's own error counters
  double fault_cooldown_s = 5.0;  // after the device reports FAULT: no re-enable before this
  int storm_recoveries = 3;       // this many re-enables within storm_window_s ...
  double storm_window_s = 10.0;
  double storm_backoff_s = 5.0;   // ... and the next waits 5 s, then 10, 20, ... up to 60 s
};

enum class HostState { kWarmup, kRun, kHold, kSafe, kLost };

inline const char* state_name(HostState s) {
  switch (s) {
    case HostState::kWarmup: return "warmup";
    case HostState::kRun: return "run";
    case HostState::kHold: return "hold";
    case HostState::kSafe: return "safe";
    case HostState::kLost: return "lost";
  }
  return "?";
}

}  // namespace gaitcast::rt
