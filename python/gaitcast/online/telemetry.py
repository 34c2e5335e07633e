"""The telemetry thread: read the device's replies, match each TELEMETRY to its target by sequence
number, time out targets that got none, and watch for a silent or faulted device."""
from __future__ import annotations

import select
import threading
import time

from gaitcast.clock import host_us, unwrap32
from gaitcast.link.protocol import DeviceState, state_name
from gaitcast.online.device_supervisor import DeviceSupervisor
from gaitcast.online.host_state import HOLD, LOST, RUN, SAFE
from gaitcast.online.session_state import SessionShared
from gaitcast.realtime import place, request_fifo


class TelemetryMatcher:
    def __init__(self, sh: SessionShared, supervisor: DeviceSupervisor, realtime_priority: int,
                 cpus: set[int] | None, threads: dict):
        self.sh, self.sup = sh, supervisor
        self.realtime_priority = realtime_priority
        self._cpus, self._threads = cpus, threads
        self._lost_probe_us = 0
        self._link_errors_seen: dict[str, int] = {}
        self.stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="gaitcast-telemetry", daemon=True)
        self._thread.start()

    def join(self, timeout_s: float) -> None:
        self.stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)

    def _loop(self) -> None:
        sh = self.sh
        # Same reasoning as the reader: a thread that holds the GIL must not be preempted by the
        # rest of the machine while the loop's sink waits for it.
        if self.realtime_priority > 2:
            request_fifo(self.realtime_priority - 2, "the telemetry thread")
        err, got = place(self._cpus)
        if err:
            sh.event("cpu_affinity_refused", thread="telemetry", error=err)
        if got:
            self._threads["telemetry"] = got
        fd = sh.sink.fileno()
        while not self.stop.is_set():
            try:
                fd = self.step(fd)
            except Exception as exc:  # this thread must outlive any bad reply; count and go on
                sh.counters["telemetry_thread_errors"] += 1
                if sh.counters["telemetry_thread_errors"] <= 3:
                    sh.event("telemetry_error", error=repr(exc))
                time.sleep(0.01)

    def step(self, fd):
        """One wake-up: read replies, time out, watch the device."""
        sh, pol = self.sh, self.sh.policy
        sh.counters["telemetry_wakeups"] += 1
        if fd is not None:
            try:
                select.select([fd], [], [], 0.02)   # wakes on a reply; GIL released
            except (OSError, ValueError):
                fd = None
        else:
            time.sleep(0.002)
        try:
            replies = sh.sink.poll()
        except Exception as exc:
            replies = []
            sh.counters["poll_errors"] += 1
            if sh.counters["poll_errors"] == 1:
                sh.event("poll_failed", error=str(exc))
        for r in replies:
            self.on_reply(r)
        self.check_link_errors()
        now = host_us()
        done = []
        with sh.lock:
            for seq, row in list(sh.pending.items()):
                if now - row["t_written_us"] > pol.telemetry_wait_s * 1e6:
                    done.append(sh.pending.pop(seq))
                    sh.counters["telemetry_missing"] += 1
            quiet_us = sh.last_sent_us - max(sh.last_reply_us, sh.t_first_send)
            if sh.sink.has_device and sh.state == RUN and sh.last_sent_us and quiet_us > pol.silent_s * 1e6:
                silent_ms = (now - max(sh.last_reply_us, sh.t_first_send)) / 1000
                sh.go(LOST, f"no reply for {silent_ms:.0f} ms")
                sh.event("device_silent", silent_ms=silent_ms)
            probe = sh.state == LOST and now - self._lost_probe_us > pol.reconnect_s * 1e6
            # Routine STATUS just after a reply: the next target is ~a period away.
            routine = (sh.sink.has_device and sh.state == RUN
                       and now - self._lost_probe_us > pol.status_every_s * 1e6
                       and 0 <= now - sh.last_reply_us < 5000)
        if sh.status_wanted:          # the device refused a target: ask it why
            routine, sh.status_wanted = True, False
        if routine:   # just after a reply, the next target is ~a period away: 20 ms is safe
            self._lost_probe_us = now
            self.sup.probe(timeout_s=0.02)
        for row in done:
            sh.finish(row)
        if probe:
            self._lost_probe_us = now
            self.sup.probe()
        return fd

    def check_link_errors(self) -> None:
        """New CRC/frame errors or NACKs counted by the link since the last look."""
        sh = self.sh
        errs = sh.sink.errors()
        seen = self._link_errors_seen
        for kind, n in errs.items():
            new = n - seen.get(kind, 0)
            if new <= 0:
                continue
            if kind == "nack_3":   # a target refused because the device is not ACTIVE
                with sh.lock:
                    if sh.state in (RUN, HOLD):
                        sh.go(SAFE, "device refused targets: not active (NACK 3)")
                        sh.event("safe_state", reason="device refused targets: not active (NACK 3)")
                        sh.status_wanted = True     # ask the device why
            if sh.counters[f"reported_{kind}"] < 20:   # the log keeps the first 20 of each kind
                sh.counters[f"reported_{kind}"] += 1
                sh.event("link_errors", error=kind, new=new, total=n)
        self._link_errors_seen = errs

    def on_reply(self, r) -> None:
        sh, sup = self.sh, self.sup
        kind, obj = r.kind, r.obj
        if kind == "telemetry":
            sh.last_reply_us = r.t_host_us
            with sh.lock:
                if sup.on_probe_telemetry(obj):   # an angle probe at ENABLE
                    return
                row = sh.pending.pop(int(obj.seq), None)
                if sh.state == LOST:
                    active = obj.state == DeviceState.ACTIVE
                    if sh.go(RUN if active else SAFE, "the device answers again"):
                        sh.event("device_back", device_state=state_name(obj.state))
            if row is None:
                sh.counters["telemetry_unmatched"] += 1
            else:
                if obj.t_rx_us is not None:
                    row["t_rx_us"] = unwrap32(int(obj.t_rx_us), int(row["t_written_us"]))
                sh.last_measured = float(obj.angle_deg)
                row.update(t_reply_us=r.t_host_us, measured_deg=float(obj.angle_deg),
                           measured_vel_dps=float(obj.velocity_dps), torque_nm=float(obj.torque_nm),
                           device_state=int(obj.state), device_faults=int(obj.faults))
                sh.counters["telemetry_received"] += 1
                sh.finish(row)
            sup.check_device(int(obj.state), int(obj.faults))
        elif kind == "status":
            sup.on_status(obj, r.t_host_us)
            sup.check_device(int(obj.state), int(obj.faults))
