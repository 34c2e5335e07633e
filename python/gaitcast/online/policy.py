"""The fault policy of an online session: what is detected, and what the session does about it.

Documented in docs/online.md ("Faults and the safety policy"); the numbers are these defaults. The
host states (RUN, HOLD, SAFE, LOST) and their transition table are in host_state.py.

| fault                          | detected by                                  | action                                   |
|--------------------------------|----------------------------------------------|------------------------------------------|
| source stalls                  | no sample for `stall_s`                      | HOLD: repeat the last safe target every  |
|                                |                                              | period (flag HELD) for up to `hold_max_s`|
|                                |                                              | then SAFE (DISABLE: compliant joint)     |
| NaN/inf, flat, saturated input | the runtime's sample checks (flags)          | the runtime holds its last safe angle    |
|                                |                                              | until a clean window; it is sent, flagged|
| wrong channels / rate / units  | checked against the bundle before start      | refused: nothing is enabled or sent      |
| stale prediction               | ready more than one period after its data    | not sent (action "stale"), a missed      |
|                                |                                              | deadline                                 |
| device silent                  | no reply for `silent_s` while sending        | LOST: stop sending targets, ask STATUS   |
|                                |                                              | every `reconnect_s`; when it answers,    |
|                                |                                              | re-enable on the next clean prediction   |
| CRC / frame errors             | the link's counters and the device's STATUS  | counted and reported; the frames are     |
|                                | (asked every `status_every_s`)               | dropped by the decoders; the targets     |
|                                |                                              | they carried get no telemetry            |
| device watchdog / SAFE / FAULT | TELEMETRY state and fault bits, NACK 3 (then | SAFE host-side: no targets until the next|
|                                | STATUS says why)                             | clean prediction, then CLEAR_FAULTS +    |
|                                |                                              | ENABLE (the device rate-limits from its  |
|                                |                                              | measured angle: no jump). After FAULT    |
|                                |                                              | (over-temperature, tracking error) not   |
|                                |                                              | before `fault_cooldown_s`; an ENABLE the |
|                                |                                              | device refuses, or `storm_recoveries`    |
|                                |                                              | re-enables within `storm_window_s`, backs|
|                                |                                              | off 5 s, 10 s, ... 60 s                  |
| Ctrl-C / SIGTERM               | signal handler                               | stop the loop, DISABLE, flush the log,   |
|                                |                                              | print the summary                        |

A restart never sends a stale target: the device is enabled only when the first fresh prediction
of this run is ready (ENABLE resets its sequence window), and a prediction older than one period
is never sent.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FaultPolicy:
    stall_s: float = 0.15       # three 50 ms periods without a sample
    hold_max_s: float = 0.5     # longest hold of the last target before the safe state
    silent_s: float = 0.3       # no device reply while sending targets
    reconnect_s: float = 0.5    # STATUS probe interval while the device is lost
    telemetry_wait_s: float = 0.5   # a target's reply later than this is logged without one
    status_every_s: float = 1.0     # GET_STATUS while running: the device's own error counters
    fault_cooldown_s: float = 5.0   # after the device reports FAULT (over-temperature, tracking
                                    # error): no re-enable before this
    storm_recoveries: int = 3       # this many re-enables within storm_window_s ...
    storm_window_s: float = 10.0
    storm_backoff_s: float = 5.0    # ... and the next waits 5 s, then 10, 20, ... up to 60 s

