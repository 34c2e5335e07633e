"""The device supervisor: ENABLE (and the joint angle that seeds the safety stage), re-enabling after
a safe state with back-off, STATUS probes, and what the device's state and fault bits mean for the
host state (docs/online.md, "Faults and the safety policy"; thresholds in policy.FaultPolicy)."""
from __future__ import annotations

import collections
import threading

from gaitcast.clock import host_us
from gaitcast.link.protocol import DeviceFault, DeviceState, fault_names, state_name
from gaitcast.online.host_state import LOST, RUN, SAFE, HOLD
from gaitcast.online.session_state import SessionShared
from gaitcast.runtime import PredictionFlag

# Clamp bits are routine (reported through counters); these are reported as events.
REPORTED_FAULTS = DeviceFault.WATCHDOG | DeviceFault.LINK_ERRORS | DeviceFault.OVER_TEMPERATURE | \
    DeviceFault.TRACKING_ERROR


class DeviceSupervisor:
    def __init__(self, sh: SessionShared):
        self.sh = sh
        self._recoveries = collections.deque()   # host times of re-enables after a safe state
        self.next_recovery_us = 0
        self._storms = 0
        self._faults_seen = 0
        self._crc_seen = 0
        self.probe_seqs: set[int] = set()        # angle probes at ENABLE, matched by seq
        self.probe_done = threading.Event()
        self.probe_angle: float | None = None

    # ---- what the device says
    def on_status(self, st, t_us: int) -> None:
        sh = self.sh
        sh.last_reply_us = t_us
        crc = int(getattr(st, "rx_crc_errors", 0)) + int(getattr(st, "rx_frame_errors", 0))
        if crc > self._crc_seen:
            sh.event("device_rx_errors", total=crc, new=crc - self._crc_seen)
            self._crc_seen = crc
        with sh.lock:
            if sh.state == LOST and sh.go(SAFE, "the device answers STATUS again"):
                sh.event("device_back", device_state=state_name(st.state))
        self.check_device(int(st.state), int(st.faults))

    def on_probe_telemetry(self, obj) -> bool:
        """True when this TELEMETRY answers an angle probe (the caller holds sh.lock)."""
        if int(obj.seq) not in self.probe_seqs:
            return False
        self.probe_seqs.discard(int(obj.seq))
        self.probe_angle = float(obj.angle_deg)
        self.probe_done.set()
        return True

    def check_device(self, state: int, faults: int) -> None:
        sh = self.sh
        new = faults & ~self._faults_seen & REPORTED_FAULTS
        if new:
            sh.event("device_fault", faults=",".join(fault_names(new)), device_state=state_name(state))
            if new & DeviceFault.WATCHDOG:
                sh.counters["watchdog_trips"] += 1
        self._faults_seen = faults
        if state == DeviceState.FAULT:    # over-temperature, tracking error: let the device cool down
            self.next_recovery_us = max(self.next_recovery_us,
                                        host_us() + int(sh.policy.fault_cooldown_s * 1e6))
        if state != DeviceState.ACTIVE:   # IDLE, SAFE or FAULT while the host thinks it is tracking
            with sh.lock:
                if sh.state in (RUN, HOLD):
                    sh.go(SAFE, f"device reports {state_name(state)}")
                    sh.event("safe_state", reason=f"device reports {state_name(state)}")

    def probe(self, timeout_s: float | None = None) -> None:
        """GET_STATUS, bounded by `timeout_s`."""
        sh = self.sh
        try:
            st = sh.sink.get_status(timeout_s)
        except Exception as exc:
            sh.counters["status_probe_failed"] += 1
            if sh.counters["status_probe_failed"] == 1:
                sh.event("status_probe_failed", error=str(exc))
            return
        if st is not None:
            self.on_status(st, host_us())

    # ---- enabling
    def backoff(self, why: str) -> None:
        self._storms += 1
        wait = min(60.0, self.sh.policy.storm_backoff_s * 2 ** (self._storms - 1))
        self.next_recovery_us = host_us() + int(wait * 1e6)
        self.sh.event("recovery_backoff", reason=why, wait_s=wait)

    def enable(self, why: str) -> None:
        sh = self.sh
        try:
            st = sh.sink.enable()
        except Exception as exc:
            refused = "refused" in str(exc) or "NACK" in str(exc)
            with sh.lock:
                sh.go(SAFE if refused else LOST, f"ENABLE {'refused' if refused else 'failed'}: {exc}")
                sh.want_enable = False
            sh.event("enable_refused" if refused else "enable_failed", error=str(exc))
            if refused:
                sh.status_wanted = True
                self.backoff("the device refused ENABLE")
            return
        if st is not None and int(getattr(st, "state", DeviceState.ACTIVE)) != DeviceState.ACTIVE:
            with sh.lock:
                sh.go(SAFE, f"ENABLE left the device {state_name(st.state)}")
                sh.want_enable = False
            sh.event("enable_refused", device_state=state_name(st.state), faults=",".join(fault_names(st.faults)))
            self.backoff("the device refused ENABLE")
            return
        seed = self.device_angle()
        if seed is not None:
            sh.runtime.seed_safety(seed[0])     # the next target is rate limited from the joint's angle
            sh.counters["safety_seeded"] += 1
        else:
            sh.counters["safety_not_seeded"] += 1
        with sh.lock:
            sh.go(RUN, f"enabled: {why}")
            sh.last_angle = None          # the device starts from its measured angle
            sh.last_sent_us = host_us()   # the hold clock starts at ENABLE
            sh.want_enable = False
            sh.last_reply_us = max(sh.last_reply_us, host_us())
        sh.counters["enables"] += 1
        sh.event("enabled", reason=why, **({"seed_deg": round(seed[0], 2), "seed_from": seed[1]}
                                           if seed is not None else {"seed_from": "none"}))
        if why != "session start":
            self._count_recovery()

    def _count_recovery(self) -> None:
        pol = self.sh.policy
        now = host_us()
        self._recoveries.append(now)
        while self._recoveries and self._recoveries[0] < now - pol.storm_window_s * 1e6:
            self._recoveries.popleft()
        if len(self._recoveries) >= pol.storm_recoveries:
            self._recoveries.clear()
            self.backoff(f"{pol.storm_recoveries} recoveries within {pol.storm_window_s:g} s")

    def device_angle(self, timeout_s: float = 0.03):
        """(the joint's measured angle, where from) right after ENABLE, or None. CAN's ENTER reply
        carries it. UART's STATUS does not: one probe target goes out (the device rate-limits it
        from where the joint is, so in the ~1 ms until its TELEMETRY the joint moves at most
        max_rate x 1 ms), then a target at the measured angle, which the device holds until the
        first prediction."""
        sh = self.sh
        a = sh.sink.angle_at_enable()
        if a is not None:
            return float(a), "enable reply"
        if not sh.sink.has_device:
            return None
        probe = sh.last_measured if sh.last_measured is not None else float(
            sh.runtime.manifest["safety"].get("hold_angle_deg", 0.0))
        self.probe_done.clear()
        if not self._send_probe(probe):
            return None
        sh.counters["angle_probes"] += 1
        if not self.probe_done.wait(timeout_s):
            sh.event("angle_probe_failed", error=f"no TELEMETRY within {timeout_s * 1000:g} ms")
            return None
        m = self.probe_angle
        self._send_probe(m)
        return m, "probe telemetry"

    def _send_probe(self, angle: float) -> bool:
        """A held target whose TELEMETRY is taken as the joint's angle, not as a session row."""
        sh = self.sh
        try:
            with sh.lock:   # the telemetry thread matches the reply only once the seq is known
                seq, _ = sh.sink.send(angle, 0.0, host_us() & 0xFFFFFFFF, int(PredictionFlag.HELD))
                self.probe_seqs.add(int(seq))
            return True
        except Exception as exc:
            sh.event("angle_probe_failed", error=str(exc))
            return False

    def disable_quietly(self) -> None:
        try:
            self.sh.sink.disable()
        except Exception as exc:
            self.sh.event("disable_failed", error=str(exc))
