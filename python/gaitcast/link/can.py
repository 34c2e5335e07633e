"""The CAN link: MIT mode of an AK-series actuator through python-can (slcan, socketcan, virtual).

MIT mode has no sequence numbers, device timestamps or states, so this link supplies them on the
host (docs/protocol.md, "CAN: how telemetry and latency are obtained"):
- the actuator answers every command frame with exactly one reply; replies are matched to the
  outstanding targets first-in first-out, giving each TELEMETRY-like record its seq and t_emg_us;
- latency is the host-measured round trip (command written -> reply read); t_rx_us is None;
- joint limits, the rate limit and the watchdog of protocol v1 are applied by the host: targets
  are clamped (and flagged) before packing, and the commanded position moves at most max_rate
  from the previous command (from the measured angle after enable: no jump). The motor's own
  timeout (no command: zero torque) is the last line of defence when the host goes silent.
"""
from __future__ import annotations

import math
import time
from collections import deque


from gaitcast.errors import ConfigError
from gaitcast.link import mit, protocol as P
from gaitcast.link.base import Link, LinkError
from gaitcast.link.can_bus_state import BusHealth, read_slcan_flags
from gaitcast.clock import wire_diff_us, wire_us


class CanLink(Link):
    kind = "can"

    def __init__(self, interface: str, channel: str, profile: str = "legacy",
                 motor: str = "AK80-9", motor_id: int = 1, gear_ratio: float = 1.0,
                 offset_rad: float = 0.0, kp: float = 100.0, kd: float = 2.0,
                 bitrate: int = 1_000_000, timeout_s: float = 0.5,
                 motor_range: mit.MotorRange | None = None, **bus_options) -> None:
        super().__init__()
        import can  # deferred: python-can (CAN links only)

        if profile not in mit.PROFILES:
            raise ConfigError(f"unknown CAN profile {profile!r}: use {' or '.join(mit.PROFILES)}")
        if not 0 <= motor_id <= 0x7F:
            raise ConfigError(f"motor id {motor_id} must be in 0..127")
        self.range = motor_range or mit.motor_range(motor)
        if not (self.range.kp_min <= kp <= self.range.kp_max and self.range.kd_min <= kd <= self.range.kd_max):
            raise ConfigError(f"kp={kp}, kd={kd} outside the motor's Kp {self.range.kp_min}.."
                              f"{self.range.kp_max}, Kd {self.range.kd_min}..{self.range.kd_max}")
        self.profile, self.motor_id, self.kp, self.kd = profile, motor_id, kp, kd
        self.map = mit.KneeMapping(gear_ratio, offset_rad)
        self.interface, self.channel, self.timeout_s = interface, channel, timeout_s
        self._cmd_id, self._cmd_ext = mit.cmd_id(profile, motor_id)
        self._reply_id, self._reply_ext = mit.reply_id(profile, motor_id)
        opts = dict(bus_options)
        # pyserial's write timeout fires after a complete write when the thread was preempted:
        # on slcan (a local serial device) write blocking, which returns at once with buffer room.
        self._send_timeout = None if interface == "slcan" else 0.01
        if interface == "slcan":
            opts.setdefault("bitrate", bitrate)
            opts.setdefault("sleep_after_open", 0.0)  # python-can waits 2 s for USB adapters
            opts.setdefault("timeout", 0.0)
        self._bus_opts = opts
        self.health = BusHealth(self.stats)
        self.reopen_every_s = 0.5     # at most one re-open attempt this often
        self._last_reopen = -1e9
        self.other_replies: dict[tuple[int, int], int] = {}  # (arbitration id, first byte) -> count
        self.bus = self._open_bus()
        self._config = P.Config()
        self._state = P.IDLE
        self._faults = 0
        self._outstanding: deque = deque(maxlen=256)  # (seq, t_emg_us, t_send_us, clamp bits)
        self._last_reply: mit.MotorReply | None = None
        self._last_cmd_angle: float | None = None
        self._angle_at_enable: float | None = None   # knee angle in the last ENTER reply (deg)
        self._last_cmd_us = 0
        self._last_frame = None
        self._telemetry: list[P.Telemetry] = []

    def _open_bus(self):
        import can  # deferred: python-can (CAN links only)
        try:
            return can.Bus(interface=self.interface, channel=self.channel, **self._bus_opts)
        except (can.CanError, OSError, ValueError) as exc:
            hint = {"slcan": "is the adapter (or gaitcast-sim can --interface slcan) on this port?",
                    "socketcan": "does the interface exist and is it up (ip link set can0 up)?",
                    "virtual": ""}[self.interface]
            raise LinkError(f"cannot open CAN {self.interface} channel {self.channel!r}: {exc}. "
                            f"{hint}") from None

    # -- bus state and recovery (docs/protocol.md, "Bus state and recovery")
    def bus_state(self, timeout_s: float | None = None) -> str:
        """Refresh and return the bus state: slcan asks the adapter's status flags (waiting at
        most timeout_s, default the link's)."""
        if self.interface == "slcan" and self.health.state != "gone":
            try:
                flags = read_slcan_flags(self.bus, self.timeout_s if timeout_s is None else timeout_s)
            except Exception as exc:  # the port vanished
                self.health.gone(f"slcan status read failed: {exc}")
            else:
                if flags is not None:
                    self.health.on_slcan_flags(flags)
        return self.health.state

    def reopen(self) -> bool:
        """Close and re-open the bus (slcan: C then O on a fresh port; socketcan: a new socket, the
        kernel's restart-ms does the controller restart). True when the bus is open again."""
        now = time.monotonic()
        if now - self._last_reopen < self.reopen_every_s:
            return False
        self._last_reopen = now
        try:
            self.bus.shutdown()
        except Exception:  # a vanished adapter cannot be closed cleanly
            pass
        try:
            self.bus = self._open_bus()
        except LinkError:
            self.stats.error("bus_reopen_failed")
            return False
        self.health.reopens += 1
        self.stats.error("bus_reopened")
        self.health.set("active", "bus re-opened")
        self._outstanding.clear()   # what was in flight before is lost
        return True

    # -- frames
    def _send(self, data: bytes) -> None:
        import can  # deferred: python-can (CAN links only)
        try:
            self.bus.send(can.Message(arbitration_id=self._cmd_id, is_extended_id=self._cmd_ext,
                                      data=data), timeout=self._send_timeout)
        except (can.CanError, OSError) as exc:
            self.stats.error("io")
            if self.interface == "slcan":      # the serial port failed: the adapter is gone
                self.health.gone(f"send failed: {exc}")
            else:                              # socketcan refuses sends while bus-off
                self.health.set("bus_off", f"send failed: {exc}")
            raise LinkError(f"CAN send on {self.interface}:{self.channel} failed: {exc}") from None
        self.stats.sent += 1

    def _is_reply(self, msg) -> bool:
        if msg.is_error_frame or msg.is_remote_frame:
            return False
        mine = msg.arbitration_id == self._reply_id and msg.is_extended_id == self._reply_ext and (
            self.profile == "cubemars_v3" or (len(msg.data) >= 1 and msg.data[0] == self.motor_id))
        if not mine and msg.arbitration_id != self._cmd_id:   # not our own command echoed
            key = (msg.arbitration_id, msg.data[0] if msg.data else -1)
            if len(self.other_replies) < 64 or key in self.other_replies:
                self.other_replies[key] = self.other_replies.get(key, 0) + 1
        return mine

    def _recv_all(self) -> list[tuple[mit.MotorReply, int]]:
        import can  # deferred: python-can (CAN links only)
        out = []
        for _ in range(1000):
            try:
                msg = self.bus.recv(timeout=0)
            except (can.CanError, OSError) as exc:
                self.stats.error("io")
                self.health.gone(f"receive failed: {exc}")
                break
            if msg is not None and msg.is_error_frame:
                self.health.on_error_frame(msg.arbitration_id, bytes(msg.data))
                continue
            if msg is None:
                ser = getattr(self.bus, "serialPortOrig", None)  # slcan: acks read as None
                if ser is not None and ser.in_waiting:
                    continue
                break
            if not self._is_reply(msg):
                continue
            try:
                rep = mit.unpack_reply(self.profile, self.range, bytes(msg.data))
            except ValueError:
                self.stats.error("frame")
                continue
            self.stats.received += 1
            self.stats.heard()
            self._last_reply = rep
            out.append((rep, wire_us()))
        return out

    def _exchange(self, data: bytes, timeout_s: float | None = None) -> mit.MotorReply:
        """Send one frame and wait for its reply (blocking commands only)."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        self.poll()  # account for what is already in flight
        n_before = len(self._outstanding)
        self._send(data)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for rep, t in self._recv_all():
                if self._outstanding and n_before:
                    self._match(rep, t)  # a late answer to a target
                    n_before -= 1
                    continue
                return rep
            time.sleep(0.0002)
        self.stats.error("timeout")
        raise LinkError(f"no answer from motor {self.motor_id} on {self.interface}:{self.channel}"
                        f" within {timeout_s * 1000:.0f} ms: {self._what_to_check()}")

    def _probe_other_ids(self, ids=range(1, 17)) -> None:
        """Exit-motor-mode (zero torque: safe before anything runs) to a few other IDs, so the
        message can say which motor is on the bus instead."""
        import can  # deferred: python-can (CAN links only)
        for i in ids:
            if i == self.motor_id:
                continue
            arb, ext = mit.cmd_id(self.profile, i)
            try:
                self.bus.send(can.Message(arbitration_id=arb, is_extended_id=ext, data=mit.EXIT),
                              timeout=self._send_timeout)
            except (can.CanError, OSError):
                return
        deadline = time.monotonic() + min(self.timeout_s, 0.2)
        while time.monotonic() < deadline:
            self._recv_all()
            time.sleep(0.002)

    def _what_to_check(self) -> str:
        if self.other_replies:
            seen = ", ".join(f"ID 0x{a:X}" + (f" (data[0] {b})" if b >= 0 else "")
                             for a, b in list(self.other_replies)[:4])
            return (f"frames came from {seen} instead: another motor ID answers, or this one is "
                    f"not in MIT mode or runs another profile than {self.profile}; set motor_id "
                    f"(--link-option motor_id=N) and profile, or put the motor in MIT mode")
        return (f"nothing answered: check the motor's power, the CAN wiring and 120 ohm "
                f"termination at both ends, the bitrate (1 Mbit/s), that the motor is in MIT "
                f"(force control) mode, its ID ({self.motor_id}) and profile ({self.profile})")

    def check_motor(self) -> float:
        """Before the first ENABLE: enter motor mode, require the expected ID's MIT reply within
        timeout_s, exit motor mode again (zero torque). Returns the measured knee angle."""
        self.other_replies.clear()
        try:
            rep = self._exchange(mit.ENTER)
        except LinkError:
            self._probe_other_ids()
            raise LinkError(f"motor {self.motor_id} did not answer enter-motor-mode within "
                            f"{self.timeout_s * 1000:.0f} ms: {self._what_to_check()}") from None
        self.last_check_reply = rep
        try:
            self._exchange(mit.EXIT)
        except LinkError:
            pass
        if rep.error == 5:
            raise LinkError(f"motor {self.motor_id} reports an encoder fault (error 5): check the "
                            "encoder and its cable before enabling")
        return self.map.to_knee(rep.p)

    # -- status
    def _status(self) -> P.Status:
        return P.Status(self._state, self._faults, self.stats.received & 0xFFFF,
                        self.stats.errors.get("crc", 0), self.stats.errors.get("frame", 0), wire_us())

    def _check_faults(self, rep: mit.MotorReply) -> None:
        if rep.error == 5:
            self._faults |= P.FAULT_SENSOR
            self._state = P.FAULT
        hot = rep.error == 1 or (rep.temperature_c is not None and rep.temperature_c > 80.0)
        if hot:
            self._faults |= P.FAULT_OVER_TEMP
            self._state = P.FAULT

    def enable(self) -> P.Status:
        if self._state in (P.SAFE, P.FAULT):
            raise LinkError(f"cannot enable in {P.STATE_NAMES[self._state]}: clear_faults() first")
        self.poll()
        if self._outstanding:      # unanswered by now: lost (an ENTER reply is no answer to them)
            self.stats.error("lost", len(self._outstanding))
            self._outstanding.clear()
        rep = self._exchange(mit.ENTER)
        self._check_faults(rep)
        if self._state == P.FAULT:
            raise LinkError("motor reports over-temperature: let it cool, then clear_faults()")
        angle = self.map.to_knee(rep.p)
        c = self._config
        if rep.error == 5 or not (c.min_angle_deg - 0.005 <= angle <= c.max_angle_deg + 0.005):
            # As the UART firmware refuses ENABLE (NACK 4 / sensor fault): the motor goes limp again.
            try:
                self._exchange(mit.EXIT)
            except LinkError:
                pass
            if rep.error == 5:
                self._state, self._faults = P.FAULT, self._faults | P.FAULT_SENSOR
                raise LinkError(f"motor {self.motor_id} reports an encoder fault (error 5): refused")
            raise LinkError(f"ENABLE refused (NACK out of range): the measured angle {angle:.2f} deg "
                            f"lies outside the limits {c.min_angle_deg:g}..{c.max_angle_deg:g} deg")
        self._state = P.ACTIVE
        self._outstanding.clear()
        self._angle_at_enable = min(max(angle, c.min_angle_deg), c.max_angle_deg)
        self._last_cmd_angle = self._angle_at_enable  # rate-limit from the measured angle
        self._last_cmd_us = wire_us()
        return self._status()

    def disable(self) -> P.Status:
        self._exchange(mit.EXIT)
        if self._state == P.ACTIVE:
            self._state = P.IDLE
        return self._status()

    def clear_faults(self) -> P.Status:
        # Targets still unanswered from before the safe state are lost; left queued, the next
        # ENTER reply would be taken for a late answer to one of them.
        if self._state in (P.SAFE, P.FAULT) and self._outstanding:
            self.stats.error("lost", len(self._outstanding))
            self._outstanding.clear()
        self._faults = 0
        if self._state in (P.SAFE, P.FAULT):
            self._state = P.IDLE
        return self._status()

    def get_status(self, timeout_s: float | None = None) -> P.Status:
        """The bus state first (slcan flags; a bus-off or vanished bus is re-opened, at most every
        reopen_every_s), then a ping: the state is read back from the motor before any
        re-ENABLE."""
        if self.bus_state(timeout_s) in ("bus_off", "gone"):
            if self._state == P.ACTIVE:
                self._state, self._faults = P.SAFE, self._faults | P.FAULT_WATCHDOG
            if not self.reopen():
                raise LinkError(f"CAN bus {self.interface}:{self.channel} is {self.health.state}; "
                                "re-open failed or not due yet")
        self.ping(timeout_s)
        return self._status()

    @property
    def angle_at_enable(self) -> float | None:
        return self._angle_at_enable

    def fileno(self) -> int | None:
        # slcan reads a serial port; socketcan has a socket; `virtual` has neither.
        ser = getattr(self.bus, "serialPortOrig", None)
        try:
            fd = ser.fileno() if ser is not None else self.bus.fileno()
        except (NotImplementedError, AttributeError, OSError, ValueError):
            return None
        return fd if isinstance(fd, int) and fd >= 0 else None

    def get_config(self) -> P.Config:
        return self._config

    def set_config(self, config: P.Config | None = None, **fields) -> P.Config:
        if self._state != P.IDLE:
            raise LinkError("set_config is accepted in IDLE only: disable() first")
        cfg = self._merge_config(self._config, config, fields)
        if not (10 <= cfg.watchdog_ms <= 10000 and cfg.min_angle_deg < cfg.max_angle_deg
                and cfg.max_rate_dps >= 1.0):
            raise LinkError(f"invalid config {cfg}: need watchdog 10..10000 ms, min < max, "
                            "max_rate >= 1 deg/s")
        self._config = cfg
        return cfg

    def ping(self, timeout_s: float | None = None) -> float:
        # The last command again when active (idempotent); a zero-gain command otherwise.
        data = self._last_frame if self._state == P.ACTIVE and self._last_frame else \
            mit.pack_command(self.profile, self.range, 0.0, 0.0, 0.0, 0.0, 0.0)
        t0 = time.monotonic()
        rep = self._exchange(data, timeout_s)
        self._check_faults(rep)
        return time.monotonic() - t0

    # -- the 50 ms loop
    def send_target(self, angle_deg: float, velocity_dps: float = 0.0, t_emg_us: int | None = None,
                    flags: int = 0) -> int:
        if not (math.isfinite(angle_deg) and math.isfinite(velocity_dps)):
            raise ConfigError(f"target angle {angle_deg} / velocity {velocity_dps} is not finite")
        seq = self.next_seq()
        self._check_watchdog()
        t = wire_us()
        if self._state != P.ACTIVE:
            self.stats.error(f"nack_{P.NACK_NOT_ENABLED}")
            return seq  # as the UART device would NACK: nothing is sent
        c = self._config
        clamp = 0
        a = min(max(angle_deg, c.min_angle_deg), c.max_angle_deg)
        if a != angle_deg:
            clamp |= P.FAULT_JOINT_CLAMP
        v = min(max(velocity_dps, -c.max_rate_dps), c.max_rate_dps)
        if v != velocity_dps:
            clamp |= P.FAULT_RATE_CLAMP
        dt = max(wire_diff_us(t, self._last_cmd_us), 1000) / 1e6
        step = c.max_rate_dps * dt
        prev = self._last_cmd_angle if self._last_cmd_angle is not None else a
        if abs(a - prev) > step:
            a = prev + math.copysign(step, a - prev)
            clamp |= P.FAULT_RATE_CLAMP
        data = mit.pack_command(self.profile, self.range, self.map.to_motor(a),
                                self.map.vel_to_motor(v), self.kp, self.kd, 0.0)
        self._outstanding.append((seq, t if t_emg_us is None else t_emg_us, t, clamp))
        self.last_send_us = t
        self._send(data)
        self._last_frame, self._last_cmd_angle, self._last_cmd_us = data, a, t
        return seq

    def _match(self, rep: mit.MotorReply, t_rx: int) -> None:
        if not self._outstanding:
            self.stats.error("unmatched")
            return
        seq, t_emg, t_send, clamp = self._outstanding.popleft()
        lat = wire_diff_us(t_rx, t_send)
        self.stats.latencies_us.append(lat)
        self._check_faults(rep)
        self._faults = (self._faults & ~(P.FAULT_JOINT_CLAMP | P.FAULT_RATE_CLAMP)) | clamp
        self._telemetry.append(P.Telemetry(
            seq, t_emg, None, self.map.to_knee(rep.p), self.map.vel_to_knee(rep.v),
            self.map.torque_to_knee(rep.t), self._state, self._faults, t_rx, lat))

    def _check_watchdog(self) -> None:
        """Protocol v1's watchdog on the host: ACTIVE -> SAFE when no target was sent, or sent
        targets stayed unanswered, for watchdog_ms. The motor went limp meanwhile (its own
        timeout), so resuming needs clear_faults() + enable(), which re-reads the measured angle:
        no jump back to a stale command."""
        if self._state != P.ACTIVE:
            return
        wd_s = self._config.watchdog_ms / 1000
        idle = wire_diff_us(wire_us(), self._last_cmd_us) / 1e6 > wd_s
        unanswered = bool(self._outstanding) and self.stats.silent_for_s() > wd_s
        if idle or unanswered:
            self._state = P.SAFE
            self._faults |= P.FAULT_WATCHDOG

    def poll(self) -> list[P.Telemetry]:
        for rep, t in self._recv_all():
            self._match(rep, t)
        self._check_watchdog()
        out, self._telemetry = self._telemetry, []
        return out

    def close(self) -> None:
        try:
            self.bus.shutdown()
        except Exception:  # closing a vanished adapter must not mask the original error
            pass


