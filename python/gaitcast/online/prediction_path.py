"""The loop thread's sink: each prediction is judged (fresh or stale, host state), its target sent,
and its row begun; and the hold policy the main thread runs between blocks.

The loop thread never blocks on the device: re-enabling after a safe state is flagged
(`want_enable`) for the main thread.
"""
from __future__ import annotations

import collections

from gaitcast.clock import host_us
from gaitcast.online.device_supervisor import DeviceSupervisor
from gaitcast.online.host_state import HOLD, LOST, RUN, SAFE
from gaitcast.online.session_state import SessionShared
from gaitcast.online.stream_clock import TrueAngle
from gaitcast.runtime import NOT_CLEAN, PredictionFlag

HELD = int(PredictionFlag.HELD)


class PredictionPath:
    def __init__(self, sh: SessionShared, fs: float, horizon_stream_s: float, truth: TrueAngle):
        self.sh = sh
        self.fs, self.horizon_stream_s, self.truth = float(fs), float(horizon_stream_s), truth
        # (end_index, t_arrival_us, t_handover_us, t_data_us) of blocks handed to the loop
        self.blocks = collections.deque()

    def on_prediction(self, p) -> None:
        # Runs on the loop's thread with the GIL: the target goes out first, the row is built after.
        sh = self.sh
        t_ready = host_us()
        s = int(p["sample_index"])
        blocks = self.blocks
        while len(blocks) > 1 and blocks[0][0] <= s:
            blocks.popleft()
        _, t_arr, t_hand, t_data = blocks[0] if blocks else (0, t_ready, t_ready, t_ready)
        flags = int(p["flags"])
        angle = float(p["angle_deg"])
        row = {"t_arrival_us": t_arr, "t_handover_us": t_hand, "t_ready_us": t_ready, "_t_data_us": t_data}
        with sh.lock:
            # Stale: its data is more than a period old, judged by when the data should have
            # arrived (a backlog released after a stall arrives "now" but is old).
            if t_ready - min(t_arr, t_data) > sh.period_us:
                row["action"] = "stale"
                sh.counters["stale"] += 1
            elif sh.state in (RUN, HOLD):
                if sh.state == HOLD:
                    sh.go(RUN, "a fresh prediction")
                    sh.hold_since = None
                self._send(row, angle, flags)
            else:
                row["action"] = "safe"
                sh.counters["not_sent_safe"] += 1
                if sh.state == SAFE and not (flags & NOT_CLEAN):
                    sh.want_enable = True     # the main thread re-enables; the loop never blocks
            row.update({"sample_index": s, "t_stream_s": s / self.fs, "angle_deg": angle,
                        "pattern": float(p["pattern"]), "mu": float(p["mu"]), "sigma": float(p["sigma"]),
                        "phase_start": float(p["phase_start"]), "phase_end": float(p["phase_end"]),
                        "flags": flags, "compute_us": int(p["total_ns"]) // 1000,
                        "true_deg": self.truth.at(s / self.fs + self.horizon_stream_s)})
        if flags & PredictionFlag.NONFINITE_INPUT:
            sh.counters["predictions_nonfinite_input"] += 1
        if flags & PredictionFlag.HELD:
            sh.counters["predictions_held_by_runtime"] += 1
        if row["action"] != "sent":
            sh.finish(row)

    def _send(self, row: dict, angle: float, flags: int) -> None:
        sh = self.sh
        vel = 0.0 if sh.last_angle is None else (angle - sh.last_angle) / (sh.period_us / 1e6)
        t_emg = int(row["t_arrival_us"]) & 0xFFFFFFFF
        row["_t_emg"] = t_emg
        try:
            seq, t_w = sh.sink.send(angle, vel, t_emg, flags & 0xFF)
        except Exception as exc:  # a broken port: the device is lost, the policy takes over
            row["action"] = "safe"
            sh.counters["not_sent_safe"] += 1
            sh.go(LOST, f"send failed: {exc}")
            sh.event("send_failed", error=str(exc))
            return
        row.update(seq=seq, t_written_us=t_w, action=row.get("action") or "sent")
        sh.last_angle, sh.last_sent_us = angle, t_w
        sh.t_first_send = sh.t_first_send or t_w
        sh.pending[seq] = row
        sh.counters["targets_sent"] += 1


class HoldPolicy:
    """Main thread, between blocks: a target missing for 1.5 periods is replaced by the last safe
    one (HOLD) well before the device's watchdog (3 periods) trips; holding lasts at most
    hold_max_s, then SAFE. A clean prediction after SAFE re-enables (after any back-off)."""

    def __init__(self, sh: SessionShared, supervisor: DeviceSupervisor):
        self.sh, self.sup = sh, supervisor

    def tick(self, now: int, stalled: bool) -> None:
        sh, pol = self.sh, self.sh.policy
        gap = now - sh.last_sent_us
        if not (sh.state == HOLD or sh.want_enable
                or (sh.state == RUN and sh.last_sent_us and gap > 1.5 * sh.period_us)):
            return     # fast path without the lock: the reader never queues behind the link
        disable = False
        with sh.lock:
            if sh.state == RUN and sh.last_sent_us and now - sh.last_sent_us > 1.5 * sh.period_us:
                why = "source stalled" if stalled else "no prediction in time"
                sh.go(HOLD, why)
                sh.hold_since = now
                sh.event("hold", reason=why)
            if sh.state == HOLD:
                if now - sh.hold_since > pol.hold_max_s * 1e6:
                    why = f"no fresh prediction for more than {pol.hold_max_s:g} s" + (
                        " (source stalled)" if stalled else "")
                    sh.go(SAFE, why)
                    sh.event("safe_state", reason=why)
                    disable = True
                elif now - sh.last_sent_us >= sh.period_us and sh.last_angle is not None:
                    self._send_hold({"angle_deg": sh.last_angle, "flags": HELD, "action": "held"})
            want = sh.want_enable
        if disable:
            self.sup.disable_quietly()
        if want and now >= self.sup.next_recovery_us:
            self.sup.enable("clean prediction after a safe state")

    def _send_hold(self, row: dict) -> None:
        sh = self.sh
        t = host_us() & 0xFFFFFFFF
        row["_t_emg"] = t
        try:
            seq, t_w = sh.sink.send(row["angle_deg"], 0.0, t, HELD)
        except Exception as exc:
            sh.go(LOST, f"send failed: {exc}")
            sh.event("send_failed", error=str(exc))
            return
        row.update(seq=seq, t_written_us=t_w)
        sh.last_sent_us = t_w
        sh.pending[seq] = row
        sh.counters["targets_held"] += 1
