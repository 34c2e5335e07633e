"""The online session: source -> runtime loop (C++, fixed 50 ms period) -> link -> telemetry.

Three threads share the work so none of them blocks another:
  main       reads the source, stamps each block's arrival, hands it to the loop's queue, and runs
             the hold policy's clock (stalls, holds, re-enabling, duration, signals)
  loop       the runtime's C++ fixed-period loop; for each prediction it calls the prediction
             path, which stamps "ready", sends the target and stamps "written"
  telemetry  polls the link, matches each TELEMETRY to its target by sequence number, watches for a
             silent or faulted device, and writes finished rows to the session log

The loop wakes on data: each cycle starts when the block that completes its stride boundary is
pushed. Its deadlines (started one stride before the first full window, `margin_ms` after a block
arrived; then a period plus `margin_ms` after the block that completed the previous boundary) are
a watchdog only: a boundary whose block is later runs a cycle without it (counted, `late_data`)
and is processed the moment it arrives.

This module composes the parts: session_state (what they share, the host state machine),
prediction_path (loop thread, hold policy), telemetry (telemetry thread), device_supervisor
(enable, probes, back-off), stream_clock, session_summary, and gaitcast.realtime.
"""
from __future__ import annotations

import gc
import signal
import sys
import threading
import time

import numpy as np

from gaitcast import realtime
from gaitcast.limits import Limits
from gaitcast.clock import host_us
from gaitcast.errors import ConfigError
from gaitcast.online.device_log import merge_device_log, read_target_log
from gaitcast.online.device_supervisor import DeviceSupervisor
from gaitcast.online.host_state import SAFE
from gaitcast.online.live_log import STATUS_NAME, EmgLogWriter, JsonLinesWriter
from gaitcast.online.policy import FaultPolicy
from gaitcast.online.prediction_path import HoldPolicy, PredictionPath
from gaitcast.online.session_log import SessionLogWriter
from gaitcast.online.session_state import SessionShared
from gaitcast.online.preflight import PreflightError, run_preflight
from gaitcast.online.session_summary import progress_line, row_order, summarize
from gaitcast.online.sources.base import check_against_bundle
from gaitcast.online.steal_attribution import StealSampler
from gaitcast.online.stream_clock import StreamAnchor, TrueAngle
from gaitcast.online.telemetry import TelemetryMatcher


class OnlineSession:
    def __init__(self, runtime, source, sink, log_dir, duration_s: float | None = None,
                 fault_policy: FaultPolicy | None = None, margin_ms: float = 5.0,
                 realtime_priority: int = 80, progress=None, meta: dict | None = None,
                 check_units: str | None = None, device_log=None, pin_cpus: bool = True):
        self.rt, self.source, self.sink = runtime, source, sink
        self.policy = fault_policy or FaultPolicy()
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
        self._cpus = realtime.split_cpus() if pin_cpus else None
        self.warmup_ms = self._warm_up()
        log = SessionLogWriter(log_dir, {
            "bundle": str(getattr(runtime, "bundle", "")), "source": source.name, "sink": sink.spec,
            "channels": list(source.channels), "fs_hz": self.fs, "horizon_ms": self.horizon_ms,
            "period_ms": self.period_ms, "speed": self.speed, "policy": vars(self.policy),
            "warmup_worst_hop_ms": self.warmup_ms, "quality": man.get("quality"),
            "emg_log": EmgLogWriter.describe(source.channels, self.fs, getattr(source, "units", "")),
            **(meta or {})}, flush_s=0.05)
        # Side logs for a live viewer (live_log.py), written by the reader thread only.
        self._emg_log = EmgLogWriter(log.folder, len(source.channels))
        self._status_log = JsonLinesWriter(log.folder / STATUS_NAME)
        self.shared = sh = SessionShared(sink, runtime, self.policy, self.period_us, log)
        self.log = log
        self.threads: dict[str, dict] = {}
        self.anchor = StreamAnchor(self.fs, self.speed)
        self.supervisor = DeviceSupervisor(sh)
        self.path = PredictionPath(sh, self.fs, self.horizon_stream_s, TrueAngle(source.true_angle()))
        self.hold = HoldPolicy(sh, self.supervisor)
        self.telemetry = TelemetryMatcher(sh, self.supervisor, realtime_priority,
                                          self._cpus[1] if self._cpus else None, self.threads)
        self._stop = threading.Event()
        self._loop = None
        self._sampler = None

    # What callers and tests read.
    state = property(lambda self: self.shared.state)
    counters = property(lambda self: self.shared.counters)
    rows = property(lambda self: self.shared.rows)

    def event(self, kind: str, t_us: int | None = None, **detail) -> None:
        self.shared.event(kind, t_us, **detail)

    def request_stop(self, *_args) -> None:
        self._stop.set()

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

    def _reader_setup(self) -> realtime.Saved:
        """SCHED_FIFO (one below the loop's priority) for the reader: a reader woken late hands a
        stride's last block over after the loop's cycle, which then waits a whole period. Then off
        the loop's CPU."""
        saved = realtime.save()
        note = realtime.request_fifo(self.realtime_priority - 1, "the reader") \
            if self.realtime_priority > 1 else "not requested"
        err, got = realtime.place(self._cpus[1] if self._cpus else None)
        if err:
            self.event("cpu_affinity_refused", thread="reader", error=err)
        if got:
            self.threads["reader"] = got
        self.counters["reader_realtime"] = int(note == "")
        if note:
            self.event("reader_not_realtime", note=note)
        return saved

    def run(self) -> dict:
        """Run until the source ends, `duration_s` passes, or a stop is requested (SIGINT/SIGTERM
        when run on the main thread). Returns the summary (also in the log)."""
        sh = self.shared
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
        saved = self._reader_setup()
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)   # the loop's sink waits for the GIL at most this long
        # A cyclic-GC pass stops every Python thread for milliseconds; the session's rows hold no
        # cycles, so collection is paused for the run (and the heap so far frozen out of it).
        gc_was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        loop_cpu = self._cpus[0] if self._cpus else -1
        self._loop = loop = self.rt.loop(sink=self.path.on_prediction, period_s=self.period_us / 1e6,
                                         queue_s=30.0, realtime_priority=self.realtime_priority,
                                         lock_memory=False, wake_on_data=True, cpu=loop_cpu,
                                         watchdog_margin_s=self.margin_ms / 1000.0)
        # Per-miss steal attribution: a sampler process off the loop's CPU (steal_attribution.py).
        self._sampler = StealSampler(self.log.folder / "steal.txt", cpu=self._cpus[0] if self._cpus else None,
                                     process_cpus=self._cpus[1] if self._cpus else None).start()
        self.telemetry.start()
        end_reason = "source ended"
        try:
            end_reason = self._read_source(loop)
        finally:
            loop.stop()
            self.supervisor.disable_quietly()
            with sh.lock:
                sh.go(SAFE, "session ended")
            self._drain_telemetry()
            self._emg_log.close()
            self._status_log.write(self._status_record(host_us()))
            self._status_log.close()
            self._sampler.stop()
            sys.setswitchinterval(old_switch)
            realtime.restore(saved)
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
        sh.rows.sort(key=row_order)
        if self.device_log is not None:
            recs = read_target_log(self.device_log)
            self.counters["device_log_matched"] = merge_device_log(sh.rows, recs, by_seq=not self.sink.is_can)
            with sh.log_lock:
                self.log.rewrite([{k: v for k, v in r.items() if not k.startswith("_")} for r in sh.rows])
        summary = self.summary(end_reason)
        src_info = self.source.info()
        if src_info is not None:
            summary["source"] = src_info
        with sh.log_lock:
            self.log.meta["counters"] = summary["counters"]
            self.log.close(summary)
        return summary

    def _read_source(self, loop) -> str:
        """The main thread's loop: blocks in, the hold policy's clock, the end conditions."""
        started, stalled = False, False
        t_first = last_data = None
        last_progress = last_status = 0
        while not self._stop.is_set():
            blk = self.source.read(timeout_s=0.02)
            now = host_us()
            if blk is not None:
                # Recorded before the push: the loop wakes on it and its sink looks it up.
                t_data = self.anchor.data_time(blk.end_index, blk.t_arrival_us, blk.t_capture_us)
                self.path.blocks.append((blk.end_index, blk.t_arrival_us, host_us(), t_data))
                acc = loop.push(blk.samples)
                if acc < blk.samples.shape[0]:
                    self.counters["queue_dropped_samples"] += blk.samples.shape[0] - acc
                self._emg_log.block(blk.start_index, blk.t_arrival_us, blk.samples)   # after the push
                if stalled:
                    self.event("source_resumed", gap_ms=(blk.t_arrival_us - last_data) / 1000)
                    stalled = False
                last_data = blk.t_arrival_us
                t_first = t_first or blk.t_arrival_us
                if not started and blk.end_index >= self.L - self.S:
                    time.sleep(self.margin_ms / 1000)
                    loop.start()
                    started = True
                    self.supervisor.enable("session start")
            elif self.source.finished:
                return self.source.end_reason or "source ended"
            if started and not stalled and last_data and now - last_data > self.policy.stall_s * 1e6:
                stalled = True
                self.counters["source_stalls"] += 1
                self.event("source_stall", no_data_ms=(now - last_data) / 1000)
            if started:
                self.hold.tick(now, stalled)
            if self.duration_s is not None and t_first and now - t_first > self.duration_s * 1e6:
                return "duration reached"
            if now - last_status > 250_000:
                last_status = now
                self._status_log.write(self._status_record(now))
            if self.progress is not None and now - last_progress > 1e6:
                last_progress = now
                self.progress(progress_line(self.shared, now, t_first))
        return "stopped by signal"

    def _status_record(self, now: int) -> dict:
        """What status.jsonl holds: plain reads of values the threads already keep (a viewer's
        only view of the policy state and the link's error counts between events)."""
        c = self.counters
        return {"t_us": now, "state": str(self.state), "link_errors": dict(self.telemetry.link_errors_seen),
                **{k: c[k] for k in ("targets_sent", "targets_held", "stale", "not_sent_safe",
                                     "telemetry_received", "telemetry_missing", "source_stalls",
                                     "queue_dropped_samples", "watchdog_trips", "enables")}}

    def _drain_telemetry(self) -> None:
        """Wait up to telemetry_wait_s for the last replies, then log what is still pending."""
        sh = self.shared
        t_end = host_us() + int(self.policy.telemetry_wait_s * 1e6)
        while host_us() < t_end:
            with sh.lock:
                if not sh.pending:
                    break
            time.sleep(0.005)
        self.telemetry.join(2.0)
        with sh.lock:
            rest = list(sh.pending.values())
            sh.pending.clear()
        for row in rest:
            self.counters["telemetry_missing"] += 1
            sh.finish(row)

    def _preflight(self) -> None:
        """Limits written and read back, the motor checked, the first angle inside the limits
        (gaitcast.online.preflight); a failure refuses the session before anything is enabled."""
        limits = Limits.from_manifest(self.rt.manifest["safety"])
        try:
            rep = run_preflight(self.shared.sink, limits)
        except PreflightError as exc:
            self.event("preflight_refused", error=str(exc))
            with self.shared.log_lock:
                self.log.close({"end_reason": "preflight refused", "error": str(exc)})
            raise
        self.log.meta["preflight"] = rep.as_dict()
        self.event("preflight", **rep.as_dict())

    def summary(self, end_reason: str = "") -> dict:
        loop_stats = self._loop.stats() if self._loop is not None else {}
        return summarize(self.shared, loop_stats=loop_stats, sampler=self._sampler, horizon_ms=self.horizon_ms,
                         period_ms=self.period_ms, margin_ms=self.margin_ms, threads=self.threads,
                         end_reason=end_reason)
