"""The online session: source -> runtime loop (C++, fixed 50 ms period) -> link -> telemetry.

Three threads share the work so none of them blocks another:
  main       reads the source, stamps each block's arrival, hands it to the loop's queue, and runs
             the fault policy's clock (stalls, holds, re-enabling, duration, signals)
  loop       the runtime's C++ fixed-period loop; for each prediction it calls `_on_prediction`,
             which stamps "ready", sends the target and stamps "written"
  telemetry  polls the link, matches each TELEMETRY to its target by sequence number, watches for a
             silent or faulted device, and writes finished rows to the session log

The loop wakes on data: each cycle starts when the block that completes its stride boundary is
pushed. Its deadlines (started one stride before the first full window, `margin_ms` after a block
arrived; then a period plus `margin_ms` after the block that completed the previous boundary) are
a watchdog only: a boundary whose block is later runs a cycle without it (counted, `late_data`)
and is processed the moment it arrives.
"""
from __future__ import annotations

import collections
import gc
import os
import select
import signal
import sys
import threading
import time

import numpy as np

from gaitcast.limits import Limits

from gaitcast.online import policy as P
from gaitcast.online.preflight import PreflightError, run_preflight
from gaitcast.online.clock import now_us, unwrap32
from gaitcast.online.device_log import merge_device_log, read_target_log
from gaitcast.online.steal_attribution import (StealSampler, attribute, attribution_summary, miss_intervals,
                                               session_steal)
from gaitcast.online.latency import latency_summary
from gaitcast.online.session_log import SessionLogWriter
from gaitcast.errors import ConfigError
from gaitcast.online.sources.base import check_against_bundle

# Runtime flag bits (docs/bundle.md): any of these means the prediction is not from a clean window.
_NOT_CLEAN = 4 | 8 | 16 | 32 | 64 | 128
_HELD = 8
_STATE_NAMES = {0: "IDLE", 1: "ACTIVE", 2: "SAFE", 3: "FAULT"}
_FAULT_NAMES = {1: "watchdog", 2: "joint_clamp", 4: "rate_clamp", 8: "link_errors",
                16: "over_temperature", 32: "tracking_error", 64: "sensor"}
_REPORTED_FAULTS = 1 | 8 | 16 | 32 | 64   # clamp bits are routine, reported through counters


class OnlineSession:
    def __init__(self, runtime, source, sink, log_dir, duration_s: float | None = None,
                 fault_policy: P.FaultPolicy | None = None, margin_ms: float = 5.0,
                 realtime_priority: int = 80, progress=None, meta: dict | None = None,
                 check_units: str | None = None, device_log=None, pin_cpus: bool = True):
        self.rt, self.source, self.sink = runtime, source, sink
        self.policy = fault_policy or P.FaultPolicy()
        self.fs = float(runtime.fs)
        man = runtime.manifest
        check_against_bundle(source, runtime.channel_names, self.fs, check_units)
        self.L, self.S = int(runtime.window_length), int(runtime.stride)
        # A replay faster than real time runs the loop faster by the same factor, so one cycle
        # still meets one stride boundary; every time below is host (wall) time.
        self.speed = float(getattr(source, "speed", 1.0) or 1.0)
        if not (0 < self.speed < float("inf")):
            raise ConfigError(f"{source.name}: an online session needs a finite replay speed (got "
                              f"{self.speed}); use speed=1 for real time or e.g. speed=4")
        self.period_us = int(round(self.S / self.fs / self.speed * 1e6))
        self.horizon_stream_s = float(man["window"]["horizon"]) / self.fs   # in stream time
        self.horizon_ms = self.horizon_stream_s / self.speed * 1000.0          # in host time
        self.period_ms = self.period_us / 1000.0
        self.duration_s, self.margin_ms, self.progress = duration_s, margin_ms, progress
        self.device_log = device_log
        self.realtime_priority = realtime_priority
        self._cpus = self._placement() if pin_cpus else None
        self.warmup_ms = self._warm_up()
        truth = source.true_angle()
        self._truth = None if truth is None else (np.asarray(truth[0], float), float(truth[1]))
        self.log = SessionLogWriter(log_dir, {
            "bundle": str(getattr(runtime, "bundle", "")), "source": source.name, "sink": sink.spec,
            "channels": list(source.channels), "fs_hz": self.fs, "horizon_ms": self.horizon_ms,
            "period_ms": self.period_ms, "speed": self.speed, "policy": vars(self.policy),
            "warmup_worst_hop_ms": self.warmup_ms,
            **(meta or {})})
        self.state = P.WARMUP
        self._lock = threading.RLock()          # state, pending, counters
        self._log_lock = threading.Lock()
        self._blocks = collections.deque()     # (end_index, t_arrival_us, t_handover_us, t_data_us)
        # (t_arrival_us, offset_us) of recent blocks: their sliding minimum is when the stream's
        # sample 0 "would" have arrived had no block been late (see _data_time).
        self._offsets = collections.deque()
        self.anchor_window_s = 10.0
        self._pending: dict[int, dict] = {}
        self.rows: list[dict] = []
        self.counters = collections.Counter()
        self._last_angle = None
        self._last_sent_us = 0
        self._last_reply_us = 0
        self._t_first_send = 0
        self._want_enable = False
        self._hold_since = None
        self._stop = threading.Event()
        self._lost_probe_us = 0
        self._crc_seen = 0
        self._link_errors_seen: dict[str, int] = {}
        self._recoveries = collections.deque()   # host times of re-enables after a safe state
        self._next_recovery_us = 0
        self._storms = 0
        self._status_wanted = False
        self._device_faults_seen = 0
        self.threads: dict[str, dict] = {}
        self._probe_seqs: set[int] = set()
        self._probe_done = threading.Event()
        self._probe_angle = None
        self._last_measured = None

    # ---- helpers -----------------------------------------------------------------------------

    def _warm_up(self, hops: int = 4) -> float:
        """Run the models a few times on noise, then reset the runtime: ONNX Runtime's first
        inferences allocate and are many times slower, and a slow first cycle after ENABLE would
        trip the device's watchdog. Returns the slowest warm-up hop in ms."""
        rng = np.random.default_rng(0)
        n = self.L + hops * self.S
        x = (rng.standard_normal((n, len(self.source.channels))) * 1e-3).astype(np.float32)
        t0 = time.perf_counter()
        preds = self.rt.process(x)
        worst = float(np.max(preds["total_ns"])) / 1e6 if len(preds) else (time.perf_counter() - t0) * 1e3
        self.rt.reset()
        self.rt.reset_histograms()
        return worst

    @staticmethod
    def _placement():
        """(loop CPU, CPUs for the session's Python threads): the loop gets the last allowed CPU
        to itself, so the reader and telemetry threads (SCHED_FIFO too) never queue behind its
        compute and the loop never migrates. None with fewer than two CPUs."""
        try:
            allowed = sorted(os.sched_getaffinity(0))
        except (AttributeError, OSError):
            return None
        if len(allowed) < 2:
            return None
        return allowed[-1], set(allowed[:-1])

    def _place_this_thread(self, name: str) -> None:
        """Keep a Python thread off the loop's CPU, and note what it actually got."""
        if self._cpus is not None:
            try:
                os.sched_setaffinity(0, self._cpus[1])
            except OSError as exc:
                self.event("cpu_affinity_refused", thread=name, error=exc.strerror)
        try:
            pol = os.sched_getscheduler(0)
            prio = os.sched_getparam(0).sched_priority
            self.threads[name] = {"policy": "SCHED_FIFO" if pol == os.SCHED_FIFO else "SCHED_OTHER",
                                  "priority": prio, "cpus": sorted(os.sched_getaffinity(0))}
        except (AttributeError, OSError):
            pass

    def event(self, kind: str, t_us: int | None = None, **detail) -> None:
        self.counters[f"event_{kind}"] += 1
        with self._log_lock:
            self.log.event(kind, t_us if t_us is not None else now_us(), state=self.state, **detail)

    def _true_at(self, t_s: float) -> float | None:
        if self._truth is None:
            return None
        a, fs = self._truth
        i = t_s * fs
        if not (0 <= i <= a.size - 1):
            return None
        j = int(i)
        f = i - j
        return float(a[j] if f == 0 or j + 1 >= a.size else a[j] * (1 - f) + a[j + 1] * f)

    def _data_time(self, blk) -> int:
        """When the block's last sample should have arrived: the sliding minimum (over the last
        `anchor_window_s`) of arrival minus stream time, plus its stream time. Blocks can arrive
        late, never early, so the minimum tracks the source's schedule (and a clock drift, within
        the window) while a burst after a stall is recognised as old data."""
        stream_us = blk.end_index / self.fs / self.speed * 1e6
        off = blk.t_arrival_us - stream_us
        q = self._offsets
        while q and q[-1][1] >= off:
            q.pop()                       # monotonic deque: the front holds the window's minimum
        q.append((blk.t_arrival_us, off))
        while q[0][0] < blk.t_arrival_us - self.anchor_window_s * 1e6:
            q.popleft()
        return int(q[0][1] + stream_us)

    def _finish(self, row: dict) -> None:
        with self._log_lock:
            self.log.row(**{k: v for k, v in row.items() if not k.startswith("_")})
        self.rows.append(row)

    def request_stop(self, *_args) -> None:
        self._stop.set()

    # ---- loop thread -------------------------------------------------------------------------

    def _on_prediction(self, p) -> None:
        # Runs on the loop's thread with the GIL: the target goes out first, the row is built after.
        t_ready = now_us()
        s = int(p["sample_index"])
        blocks = self._blocks
        while len(blocks) > 1 and blocks[0][0] <= s:
            blocks.popleft()
        _, t_arr, t_hand, t_data = blocks[0] if blocks else (0, t_ready, t_ready, t_ready)
        flags = int(p["flags"])
        angle = float(p["angle_deg"])
        row = {"t_arrival_us": t_arr, "t_handover_us": t_hand, "t_ready_us": t_ready, "_t_data_us": t_data}
        with self._lock:
            # Stale: its data is more than a period old, judged by when the data should have
            # arrived (a backlog released after a stall arrives "now" but is old).
            if t_ready - min(t_arr, t_data) > self.period_us:
                row["action"] = "stale"
                self.counters["stale"] += 1
            elif self.state in (P.RUN, P.HOLD):
                if self.state == P.HOLD:
                    self.state = P.RUN
                    self._hold_since = None
                self._send(row, angle, flags)
            else:
                row["action"] = "safe"
                self.counters["not_sent_safe"] += 1
                if self.state == P.SAFE and not (flags & _NOT_CLEAN):
                    self._want_enable = True     # the main thread re-enables; the loop never blocks
            row.update({"sample_index": s, "t_stream_s": s / self.fs, "angle_deg": angle,
                        "pattern": float(p["pattern"]), "mu": float(p["mu"]), "sigma": float(p["sigma"]),
                        "phase_start": float(p["phase_start"]), "phase_end": float(p["phase_end"]),
                        "flags": flags, "compute_us": int(p["total_ns"]) // 1000,
                        "true_deg": self._true_at(s / self.fs + self.horizon_stream_s)})
        if flags & 16:
            self.counters["predictions_nonfinite_input"] += 1
        if flags & _HELD:
            self.counters["predictions_held_by_runtime"] += 1
        if row["action"] != "sent":
            self._finish(row)

    def _send(self, row: dict, angle: float, flags: int) -> None:
        vel = 0.0 if self._last_angle is None else (angle - self._last_angle) / (self.period_us / 1e6)
        t_emg = int(row["t_arrival_us"]) & 0xFFFFFFFF
        row["_t_emg"] = t_emg
        try:
            seq, t_w = self.sink.send(angle, vel, t_emg, flags & 0xFF)
        except Exception as exc:  # a broken port: the device is lost, the policy takes over
            row["action"] = "safe"
            self.counters["not_sent_safe"] += 1
            self.state = P.LOST
            self.event("send_failed", error=str(exc))
            return
        row.update(seq=seq, t_written_us=t_w, action=row.get("action") or "sent")
        self._last_angle, self._last_sent_us = angle, t_w
        self._t_first_send = self._t_first_send or t_w
        self._pending[seq] = row
        self.counters["targets_sent"] += 1

    # ---- telemetry thread --------------------------------------------------------------------

    def _telemetry_loop(self) -> None:
        pol = self.policy
        # Same reasoning as the reader: a thread that holds the GIL must not be preempted by the
        # rest of the machine while the loop's sink waits for it.
        if self.realtime_priority > 2 and hasattr(os, "sched_setscheduler"):
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority - 2))
            except OSError:
                pass
        self._place_this_thread("telemetry")
        fd = self.sink.fileno()
        while not self._tele_stop.is_set():
            try:
                fd = self._telemetry_step(fd, pol)
            except Exception as exc:  # this thread must outlive any bad reply; count and go on
                self.counters["telemetry_thread_errors"] += 1
                if self.counters["telemetry_thread_errors"] <= 3:
                    self.event("telemetry_error", error=repr(exc))
                time.sleep(0.01)

    def _telemetry_step(self, fd, pol):
        """One wake-up of the telemetry thread: read replies, time out, watch the device."""
        self.counters["telemetry_wakeups"] += 1
        if fd is not None:
            try:
                select.select([fd], [], [], 0.02)   # wakes on a reply; GIL released
            except (OSError, ValueError):
                fd = None
        else:
            time.sleep(0.002)
        try:
            replies = self.sink.poll()
        except Exception as exc:
            replies = []
            self.counters["poll_errors"] += 1
            if self.counters["poll_errors"] == 1:
                self.event("poll_failed", error=str(exc))
        for r in replies:
            self._on_reply(r)
        self._check_link_errors()
        now = now_us()
        done = []
        with self._lock:
            for seq, row in list(self._pending.items()):
                if now - row["t_written_us"] > pol.telemetry_wait_s * 1e6:
                    done.append(self._pending.pop(seq))
                    self.counters["telemetry_missing"] += 1
            if (self.sink.has_device and self.state == P.RUN and self._last_sent_us
                    and self._last_sent_us - max(self._last_reply_us, self._t_first_send)
                    > pol.silent_s * 1e6):
                self.state = P.LOST
                self.event("device_silent", silent_ms=(now - max(self._last_reply_us,
                                                                self._t_first_send)) / 1000)
            probe = self.state == P.LOST and now - self._lost_probe_us > pol.reconnect_s * 1e6
            # Routine STATUS just after a reply: the next target is ~a period away.
            routine = (self.sink.has_device and self.state == P.RUN
                       and now - self._lost_probe_us > pol.status_every_s * 1e6
                       and 0 <= now - self._last_reply_us < 5000)
        if self._status_wanted:          # the device refused a target: ask it why
            routine, self._status_wanted = True, False
        if routine:   # just after a reply, the next target is ~a period away: 20 ms is safe
            self._lost_probe_us = now
            self._probe_device(timeout_s=0.02)
        for row in done:
            self._finish(row)
        if probe:
            self._lost_probe_us = now
            self._probe_device()
        return fd

    def _check_link_errors(self) -> None:
        """New CRC/frame errors or NACKs counted by the link since the last look."""
        errs = self.sink.errors()
        seen = self._link_errors_seen
        for kind, n in errs.items():
            new = n - seen.get(kind, 0)
            if new <= 0:
                continue
            if kind == "nack_3":   # a target refused because the device is not ACTIVE
                with self._lock:
                    if self.state in (P.RUN, P.HOLD):
                        self.state = P.SAFE
                        self.event("safe_state", reason="device refused targets: not active (NACK 3)")
                        self._status_wanted = True     # ask the device why
            if self.counters[f"reported_{kind}"] < 20:   # the log keeps the first 20 of each kind
                self.counters[f"reported_{kind}"] += 1
                self.event("link_errors", error=kind, new=new, total=n)
        self._link_errors_seen = errs

    def _probe_device(self, timeout_s: float | None = None) -> None:
        try:
            st = self.sink.get_status(timeout_s)
        except Exception as exc:
            self.counters["status_probe_failed"] += 1
            if self.counters["status_probe_failed"] == 1:
                self.event("status_probe_failed", error=str(exc))
            return
        if st is not None:
            self._on_status(st, now_us())

    def _on_status(self, st, t_us: int) -> None:
        self._last_reply_us = t_us
        crc = int(getattr(st, "rx_crc_errors", 0)) + int(getattr(st, "rx_frame_errors", 0))
        if crc > self._crc_seen:
            self.event("device_rx_errors", total=crc, new=crc - self._crc_seen)
            self._crc_seen = crc
        with self._lock:
            if self.state == P.LOST:
                self.state = P.SAFE
                self.event("device_back", device_state=_STATE_NAMES.get(st.state, st.state))
        self._check_device(int(st.state), int(st.faults))

    def _on_reply(self, r) -> None:
        kind, obj = r.kind, r.obj
        if kind == "telemetry":
            self._last_reply_us = r.t_host_us
            with self._lock:
                if int(obj.seq) in self._probe_seqs:   # an angle probe at ENABLE (_device_angle)
                    self._probe_seqs.discard(int(obj.seq))
                    self._probe_angle = float(obj.angle_deg)
                    self._probe_done.set()
                    return
                row = self._pending.pop(int(obj.seq), None)
                if self.state == P.LOST:
                    self.state = P.SAFE if obj.state != 1 else P.RUN
                    self.event("device_back", device_state=_STATE_NAMES.get(obj.state, obj.state))
            if row is None:
                self.counters["telemetry_unmatched"] += 1
            else:
                if obj.t_rx_us is not None:
                    row["t_rx_us"] = unwrap32(int(obj.t_rx_us), int(row["t_written_us"]))
                self._last_measured = float(obj.angle_deg)
                row.update(t_reply_us=r.t_host_us, measured_deg=float(obj.angle_deg),
                           measured_vel_dps=float(obj.velocity_dps), torque_nm=float(obj.torque_nm),
                           device_state=int(obj.state), device_faults=int(obj.faults))
                self.counters["telemetry_received"] += 1
                self._finish(row)
            self._check_device(int(obj.state), int(obj.faults))
        elif kind == "status":
            self._on_status(obj, r.t_host_us)
            self._check_device(int(obj.state), int(obj.faults))

    def _check_device(self, state: int, faults: int) -> None:
        new = faults & ~self._device_faults_seen & _REPORTED_FAULTS
        if new:
            names = [n for b, n in _FAULT_NAMES.items() if new & b]
            self.event("device_fault", faults=",".join(names), device_state=_STATE_NAMES.get(state, state))
            if new & 1:
                self.counters["watchdog_trips"] += 1
        self._device_faults_seen = faults
        if state == 3:    # FAULT (over-temperature, tracking error): let the device cool down
            self._next_recovery_us = max(self._next_recovery_us,
                                         now_us() + int(self.policy.fault_cooldown_s * 1e6))
        if state != 1:   # IDLE, SAFE or FAULT while the host thinks it is tracking
            with self._lock:
                if self.state in (P.RUN, P.HOLD):
                    self.state = P.SAFE
                    self.event("safe_state", reason=f"device reports {_STATE_NAMES.get(state, state)}")

    # ---- main thread -------------------------------------------------------------------------

    def _backoff(self, why: str) -> None:
        self._storms += 1
        wait = min(60.0, self.policy.storm_backoff_s * 2 ** (self._storms - 1))
        self._next_recovery_us = now_us() + int(wait * 1e6)
        self.event("recovery_backoff", reason=why, wait_s=wait)

    def _enable(self, why: str) -> None:
        try:
            st = self.sink.enable()
        except Exception as exc:
            refused = "refused" in str(exc) or "NACK" in str(exc)
            with self._lock:
                self.state, self._want_enable = (P.SAFE if refused else P.LOST), False
            self.event("enable_refused" if refused else "enable_failed", error=str(exc))
            if refused:
                self._status_wanted = True
                self._backoff("the device refused ENABLE")
            return
        if st is not None and int(getattr(st, "state", 1)) != 1:
            with self._lock:
                self.state, self._want_enable = P.SAFE, False
            names = [n for b, n in _FAULT_NAMES.items() if int(st.faults) & b]
            self.event("enable_refused", device_state=_STATE_NAMES.get(st.state, st.state),
                       faults=",".join(names))
            self._backoff("the device refused ENABLE")
            return
        seed = self._device_angle()
        if seed is not None:
            self.rt.seed_safety(seed[0])     # the next target is rate limited from the joint's angle
            self.counters["safety_seeded"] += 1
        else:
            self.counters["safety_not_seeded"] += 1
        with self._lock:
            self.state = P.RUN
            self._last_angle = None          # the device starts from its measured angle
            self._last_sent_us = now_us()    # the hold clock starts at ENABLE
            self._want_enable = False
            self._last_reply_us = max(self._last_reply_us, now_us())
        self.counters["enables"] += 1
        self.event("enabled", reason=why, **({"seed_deg": round(seed[0], 2), "seed_from": seed[1]}
                                             if seed is not None else {"seed_from": "none"}))
        if why != "session start":
            now = now_us()
            self._recoveries.append(now)
            while self._recoveries and self._recoveries[0] < now - self.policy.storm_window_s * 1e6:
                self._recoveries.popleft()
            if len(self._recoveries) >= self.policy.storm_recoveries:
                self._recoveries.clear()
                self._backoff(f"{self.policy.storm_recoveries} recoveries within "
                              f"{self.policy.storm_window_s:g} s")

    def _device_angle(self, timeout_s: float = 0.03):
        """(the joint's measured angle, where from) right after ENABLE, or None. CAN's ENTER reply
        carries it. UART's STATUS does not: one probe target goes out (the device rate-limits it
        from where the joint is, so in the ~1 ms until its TELEMETRY the joint moves at most
        max_rate x 1 ms), then a target at the measured angle, which the device holds until the
        first prediction."""
        a = self.sink.angle_at_enable()
        if a is not None:
            return float(a), "enable reply"
        if not self.sink.has_device:
            return None
        probe = self._last_measured if self._last_measured is not None else float(
            self.rt.manifest["safety"].get("hold_angle_deg", 0.0))
        self._probe_done.clear()
        if not self._send_probe(probe):
            return None
        self.counters["angle_probes"] += 1
        if not self._probe_done.wait(timeout_s):
            self.event("angle_probe_failed", error=f"no TELEMETRY within {timeout_s * 1000:g} ms")
            return None
        m = self._probe_angle
        self._send_probe(m)
        return m, "probe telemetry"

    def _send_probe(self, angle: float) -> bool:
        """A held target whose TELEMETRY is taken as the joint's angle, not as a session row."""
        try:
            with self._lock:   # the telemetry thread matches the reply only once the seq is known
                seq, _ = self.sink.send(angle, 0.0, now_us() & 0xFFFFFFFF, _HELD)
                self._probe_seqs.add(int(seq))
            return True
        except Exception as exc:
            self.event("angle_probe_failed", error=str(exc))
            return False

    def _policy_tick(self, now: int, stalled: bool) -> None:
        # A target missing for 1.5 periods is replaced by the last safe one (HOLD) well before
        # the device's watchdog (3 periods) trips; holding lasts at most hold_max_s.
        gap = now - self._last_sent_us
        if not (self.state == P.HOLD or self._want_enable
                or (self.state == P.RUN and self._last_sent_us and gap > 1.5 * self.period_us)):
            return     # fast path without the lock: the reader never queues behind the link
        pol = self.policy
        disable = False
        with self._lock:
            if self.state == P.RUN and self._last_sent_us and now - self._last_sent_us > 1.5 * self.period_us:
                self.state = P.HOLD
                self._hold_since = now
                self.event("hold", reason="source stalled" if stalled else "no prediction in time")
            if self.state == P.HOLD:
                if now - self._hold_since > pol.hold_max_s * 1e6:
                    self.state = P.SAFE
                    self.event("safe_state", reason=f"no fresh prediction for more than {pol.hold_max_s:g} s"
                               + (" (source stalled)" if stalled else ""))
                    disable = True
                elif now - self._last_sent_us >= self.period_us and self._last_angle is not None:
                    self._send_hold({"angle_deg": self._last_angle, "flags": _HELD, "action": "held"})
            want = self._want_enable
        if disable:
            self._disable_quietly()
        if want and now >= self._next_recovery_us:
            self._enable("clean prediction after a safe state")

    def _send_hold(self, row: dict) -> None:
        angle = row["angle_deg"]
        t = now_us() & 0xFFFFFFFF
        row["_t_emg"] = t
        try:
            seq, t_w = self.sink.send(angle, 0.0, t, _HELD)
        except Exception as exc:
            self.state = P.LOST
            self.event("send_failed", error=str(exc))
            return
        row.update(seq=seq, t_written_us=t_w)
        self._last_sent_us = t_w
        self._pending[seq] = row
        self.counters["targets_held"] += 1

    def _disable_quietly(self) -> None:
        try:
            self.sink.disable()
        except Exception as exc:
            self.event("disable_failed", error=str(exc))

    def _reader_realtime(self) -> str:
        """Ask SCHED_FIFO (one below the loop's priority) for this reader thread: a reader woken
        late hands a stride's last block over after the loop's cycle, which then waits a whole
        period. Returns "" when granted, else why not."""
        if self.realtime_priority <= 1 or not hasattr(os, "sched_setscheduler"):
            return "not requested"
        try:
            self._old_sched = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority - 1))
            return ""
        except OSError as exc:
            self._old_sched = None
            return (f"SCHED_FIFO refused for the reader ({exc.strerror}); needs CAP_SYS_NICE or an "
                    "rtprio limit: expect occasional late cycles under load")

    def _reader_restore(self) -> None:
        aff = getattr(self, "_old_affinity", None)
        if aff:
            try:
                os.sched_setaffinity(0, aff)
            except OSError:
                pass
        old = getattr(self, "_old_sched", None)
        if old is not None:
            try:
                os.sched_setscheduler(0, old[0], old[1])
            except OSError:
                pass

    def run(self) -> dict:
        """Run until the source ends, `duration_s` passes, or a stop is requested (SIGINT/SIGTERM
        when run on the main thread). Returns the summary (also in the log)."""
        old_handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old_handlers[sig] = signal.signal(sig, self.request_stop)
        try:
            self._preflight()    # a stop requested meanwhile ends the session right after it
        except BaseException:
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
            raise
        rt_note = self._reader_realtime()
        try:
            self._old_affinity = os.sched_getaffinity(0)
        except (AttributeError, OSError):
            self._old_affinity = None
        self._place_this_thread("reader")
        self.counters["reader_realtime"] = int(rt_note == "")
        if rt_note:
            self.event("reader_not_realtime", note=rt_note)
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)   # the loop's sink waits for the GIL at most this long
        # A cyclic-GC pass stops every Python thread for milliseconds; the session's rows hold no
        # cycles, so collection is paused for the run (and the heap so far frozen out of it).
        gc_was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        loop = self.rt.loop(sink=self._on_prediction, period_s=self.period_us / 1e6, queue_s=30.0,
                            realtime_priority=self.realtime_priority, lock_memory=False,
                            wake_on_data=True, cpu=self._cpus[0] if self._cpus else -1,
                            watchdog_margin_s=self.margin_ms / 1000.0)
        self._loop = loop
        # Per-miss steal attribution: a sampler process off the loop's CPU (steal_attribution.py).
        self._sampler = StealSampler(self.log.folder / "steal.txt", cpu=self._cpus[0] if self._cpus else None,
                                     process_cpus=self._cpus[1] if self._cpus else None).start()
        self._tele_stop = threading.Event()
        tele = threading.Thread(target=self._telemetry_loop, name="gaitcast-telemetry", daemon=True)
        tele.start()
        started = False
        t_first = None
        last_data = None
        stalled = False
        last_progress = 0
        end_reason = "source ended"
        try:
            while not self._stop.is_set():
                blk = self.source.read(timeout_s=0.02)
                now = now_us()
                if blk is not None:
                    # Recorded before the push: the loop wakes on it and its sink looks it up.
                    t_data = self._data_time(blk)
                    t_hand = now_us()
                    self._blocks.append((blk.end_index, blk.t_arrival_us, t_hand, t_data))
                    acc = loop.push(blk.samples)
                    if acc < blk.samples.shape[0]:
                        self.counters["queue_dropped_samples"] += blk.samples.shape[0] - acc
                    if stalled:
                        self.event("source_resumed", gap_ms=(blk.t_arrival_us - last_data) / 1000)
                        stalled = False
                    last_data = blk.t_arrival_us
                    t_first = t_first or blk.t_arrival_us
                    if not started and blk.end_index >= self.L - self.S:
                        time.sleep(self.margin_ms / 1000)
                        loop.start()
                        started = True
                        self._enable("session start")
                elif self.source.finished:
                    break
                if started and not stalled and last_data and now - last_data > self.policy.stall_s * 1e6:
                    stalled = True
                    self.counters["source_stalls"] += 1
                    self.event("source_stall", no_data_ms=(now - last_data) / 1000)
                if started:
                    self._policy_tick(now, stalled)
                if self.duration_s is not None and t_first and now - t_first > self.duration_s * 1e6:
                    end_reason = "duration reached"
                    break
                if self.progress is not None and now - last_progress > 1e6:
                    last_progress = now
                    self.progress(self._progress_line(now, t_first))
            else:
                end_reason = "stopped by signal"
        finally:
            loop.stop()
            self._disable_quietly()
            with self._lock:
                self.state = P.SAFE
            t_end = now_us() + int(self.policy.telemetry_wait_s * 1e6)
            while now_us() < t_end:
                with self._lock:
                    if not self._pending:
                        break
                time.sleep(0.005)
            self._tele_stop.set()
            tele.join(2.0)
            self._sampler.stop()
            with self._lock:
                rest = list(self._pending.values())
                self._pending.clear()
            for row in rest:
                self.counters["telemetry_missing"] += 1
                self._finish(row)
            sys.setswitchinterval(old_switch)
            self._reader_restore()
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
        self.rows.sort(key=lambda r: (r.get("t_ready_us") or r.get("t_written_us") or 0))
        if self.device_log is not None:
            recs = read_target_log(self.device_log)
            self.counters["device_log_matched"] = merge_device_log(self.rows, recs, by_seq=not self.sink.is_can)
            with self._log_lock:
                self.log.rewrite([{k: v for k, v in r.items() if not k.startswith("_")} for r in self.rows])
        summary = self.summary(end_reason)
        with self._log_lock:
            self.log.meta["counters"] = summary["counters"]
            self.log.close(summary)
        return summary

    def _preflight(self) -> None:
        """Limits written and read back, the motor checked, the first angle inside the limits
        (gaitcast.online.preflight); a failure refuses the session before anything is enabled."""
        limits = Limits.from_manifest(self.rt.manifest["safety"])
        try:
            rep = run_preflight(self.sink, limits)
        except PreflightError as exc:
            self.event("preflight_refused", error=str(exc))
            with self._log_lock:
                self.log.close({"end_reason": "preflight refused", "error": str(exc)})
            raise
        self.log.meta["preflight"] = rep.as_dict()
        self.event("preflight", **rep.as_dict())

    def _progress_line(self, now: int, t_first) -> str:
        el = (now - t_first) / 1e6 if t_first else 0.0
        c = self.counters
        return (f"  {el:6.1f} s  state {self.state:6s} targets {c['targets_sent']:5d}  telemetry "
                f"{c['telemetry_received']:5d}  stale {c['stale']}  events "
                f"{sum(v for k, v in c.items() if k.startswith('event_'))}")

    def _steal_samples(self, loop_stats: dict) -> dict | None:
        """The steal sampler's recording (steal_attribution.py); None without a sampler."""
        sampler = getattr(self, "_sampler", None)
        if sampler is None:
            return None
        samples = sampler.samples()
        if samples["loop_ms"] is not None and int(loop_stats.get("cpu", -1)) != sampler.cpu:
            samples["loop_ms"] = None          # the loop was not pinned where planned: all CPUs
        return samples

    def _steal_attribution(self, rows, missed_cycles: int, samples: dict | None) -> dict:
        """Which missed deadlines fell where the host stole the loop's CPU (steal_attribution.py)."""
        if samples is None:
            return {}
        misses = miss_intervals(rows, self.period_us, self.margin_ms * 1000.0, missed_cycles)
        return attribution_summary(attribute(misses, samples, period_us=self._sampler.period_s * 1e6),
                                   self._sampler.cost())

    def summary(self, end_reason: str = "") -> dict:
        rows = sorted(self.rows, key=lambda r: (r.get("t_ready_us") or r.get("t_written_us") or 0))
        cols = {k: np.array([r.get(k) if r.get(k) is not None else np.nan for r in rows], dtype=float)
                for k in ("t_arrival_us", "t_handover_us", "t_ready_us", "t_written_us", "t_rx_us",
                          "t_apply_us", "t_reply_us", "compute_us")}
        cols["action"] = np.array([r.get("action") for r in rows], dtype=object)
        loop_stats = self._loop.stats() if hasattr(self, "_loop") else {}
        missed_cycles = int(loop_stats.get("missed_cycles", 0))
        lat = latency_summary(cols, self.horizon_ms, self.period_ms, skipped_boundaries=missed_cycles)
        counters = dict(self.counters)
        counters["skipped_boundaries"] = missed_cycles
        counters.update({f"runtime_{k}": v for k, v in self.rt.counters().items()
                         if not isinstance(v, (list, tuple))})
        try:
            counters.update({f"link_{k}": v for k, v in self.sink.stats().items()
                             if isinstance(v, (int, float))})
        except Exception:
            pass
        samples = self._steal_samples(loop_stats)
        counters.update(session_steal(samples))
        return {
            **lat, **self._steal_attribution(rows, missed_cycles, samples), "end_reason": end_reason,
            "targets_sent": int(self.counters["targets_sent"]),
            "targets_held": int(self.counters["targets_held"]),
            "telemetry_received": int(self.counters["telemetry_received"]),
            "stale": int(self.counters["stale"]),
            "not_sent_safe": int(self.counters["not_sent_safe"]),
            "loop": {**{k: v for k, v in loop_stats.items() if isinstance(v, (int, float, str, bool))},
                     **{f"{k}_ms": {q: loop_stats[k][f"{q}_ns"] / 1e6 for q in ("p50", "p99", "max")}
                        for k in ("gil_wait", "wake_late", "output") if k in loop_stats}},
            "threads": dict(self.threads),
            "counters": counters,
            **({"bus": bus} if (bus := self._bus_summary()) else {}),
        }

    def _bus_summary(self) -> dict | None:
        try:
            bus = self.sink.bus_summary()
        except Exception:  # a summary must not fail on a vanished link
            return None
        if bus is not None:
            bus["reenables"] = max(0, int(self.counters["enables"]) - 1)
        return bus
