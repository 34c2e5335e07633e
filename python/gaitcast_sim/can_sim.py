"""The CAN simulator: an AK-series actuator in MIT mode (C core) driving the emulated knee, behind
python-can's virtual bus, SocketCAN, or an SLCAN adapter on a pseudo-terminal."""
from __future__ import annotations

import time

from gaitcast_sim import _firmware
from gaitcast.clock import wire_us
from gaitcast_sim.faults import Faults
from gaitcast_sim.logs import TargetLog, percentiles
from gaitcast_sim.runner import Runner
from dataclasses import asdict
from gaitcast.link import mit
from gaitcast_sim.pty_link import PtyLink
from gaitcast_sim.slcan import SlcanAdapter

INTERFACES = ("slcan", "virtual", "socketcan")


def frame_bits(extended: bool, dlc: int) -> int:
    """Bits on the wire of a data frame, with the worst-case bit stuffing of the stuffed part."""
    base = (67 if extended else 47) + 8 * dlc
    stuffed = base - 13  # EOF, ACK delimiter and intermission are not stuffed
    return base + (stuffed - 1) // 4


class CanSimulator(Runner):
    name = "gaitcast-sim-can"

    def __init__(self, interface: str = "virtual", channel: str = "gaitcast",
                 pty_link: str | None = None, profile: str = "legacy", motor: str = "AK80-9",
                 motor_id: int = 1, gear_ratio: float = 1.0, offset_rad: float = 0.0,
                 motor_timeout_ms: float = 100.0, legacy_long: bool = True,
                 frame_time: bool = False, faults: Faults | None = None,
                 candump_log: str | None = None, target_log: str | None = None,
                 duration_s: float | None = None, status_line: bool = False,
                 start_angle_deg: float = 10.0, knee: dict | None = None, motor_range=None,
                 mit_mode: bool = True) -> None:
        super().__init__(faults, duration_s, status_line)


        if interface not in INTERFACES:
            raise ValueError(f"CAN interface {interface!r}: choose one of {', '.join(INTERFACES)}")
        if not 0 <= motor_id <= 0x7F:
            raise ValueError(f"motor id {motor_id} must be in 0..127")
        rng = motor_range or mit.motor_range(motor)
        self.range = rng
        self.actuator = _firmware.MitActuator(profile, asdict(rng), motor_id,
                                              int(motor_timeout_ms * 1000), gear_ratio, offset_rad,
                                              legacy_long, wire_us(), start_angle_deg, knee or {})
        self.interface, self.profile = interface, profile
        # False: the motor runs another control mode (servo, velocity...) and ignores MIT frames,
        # as an AK motor does until it is switched to MIT mode: the fault of TMotorCANControl #19.
        self.mit_mode = mit_mode
        self.frame_time = frame_time
        self.bitrate = 1_000_000
        self.targets = TargetLog(target_log)
        self._n_cmd = 0
        self.rx_frames = 0
        self.tx_frames = 0
        self.other_frames = 0
        self._bus = None
        self._adapter = None
        self.pty = None
        if interface == "slcan":
            self.pty = PtyLink(pty_link)
            self._adapter = SlcanAdapter(self.pty, self._on_frame, self._bus_fault)
            self.path = self.pty.path
        else:
            import can  # deferred: python-can (CAN links only)
            try:
                self._bus = can.Bus(interface=interface, channel=channel,
                                    receive_own_messages=False)
            except (can.CanError, OSError, ValueError) as exc:
                raise RuntimeError(f"cannot open {interface} CAN channel {channel!r}: {exc}") from None
            self.path = f"{interface}:{channel}"
        self._log = None
        if candump_log:
            import can  # deferred: python-can (CAN links only)
            self._log = can.CanutilsLogWriter(candump_log, channel="can0")

    # -- link
    def fileno(self):
        if self.pty is not None:
            return self.pty.fileno() if self.pty.master >= 0 else None
        return None

    def wait(self, timeout_s: float) -> None:
        if self._bus is None:
            return super().wait(timeout_s)
        if self.disconnected:
            time.sleep(timeout_s)
            return
        msg = self._bus.recv(timeout=timeout_s)
        if msg is not None and not msg.is_error_frame and not msg.is_remote_frame:
            self._on_frame(msg.arbitration_id, msg.is_extended_id, bytes(msg.data), wire_us())

    def on_readable(self, t_us: int) -> None:
        data = self.pty.read()
        if data:
            self._adapter.feed(data, t_us)

    def _on_frame(self, arb: int, ext: bool, data: bytes, t_us: int) -> None:
        self.rx_frames += 1
        self._log_msg(arb, ext, data, rx=True)
        t_s = time.monotonic() - self.started_at
        for chunk, delay_s in self.faults.apply(data, t_s):
            if chunk != data:  # a corrupted frame fails the CAN CRC: the controller drops it
                continue
            due = self.unwrapped_now() + int(delay_s * 1e6)
            if self.frame_time:
                due += int(frame_bits(ext, len(data)) * 1e6 / self.bitrate)
            if due <= self.unwrapped_now():
                self._deliver(arb, data, t_us)
            else:
                self.schedule(due, self._deliver_due, arb, data)

    def _deliver_due(self, arb: int, data: bytes) -> None:
        self._deliver(arb, data, wire_us())

    def _bus_fault(self) -> str | None:
        t_s = time.monotonic() - self.started_at
        if self.faults.bus_off_at(t_s):
            return "bus_off"
        return "passive" if self.faults.error_burst(t_s) else None

    def _deliver(self, arb: int, data: bytes, t_us: int) -> None:
        self.actuator.advance(t_us)
        if not self.mit_mode or (self._bus is not None and self._bus_fault() == "bus_off"):
            self.other_frames += 1
            return
        reply = self.actuator.receive(arb, data, t_us)
        if reply is None:
            self.other_frames += 1
            return
        if len(data) == 8 and data[:7] != b"\xff" * 7:  # a command, not a special frame
            self.targets.received(self._n_cmd & 0xFFFF, None, t_us)
            self._pending_apply = self._n_cmd & 0xFFFF
            self._n_cmd += 1
        if self.faults.silent(time.monotonic() - self.started_at):
            return
        rid, ext = self.actuator.reply_id, self.actuator.extended
        if self.frame_time:
            due = self.unwrapped_now() + int(frame_bits(ext, len(reply)) * 1e6 / self.bitrate)
            self.schedule(due, self._send, rid, ext, reply)
        else:
            self._send(rid, ext, reply)

    def _send(self, arb: int, ext: bool, data: bytes) -> None:
        if self.disconnected:
            return
        self.tx_frames += 1
        self._log_msg(arb, ext, data, rx=False)
        if self._adapter is not None:
            self._adapter.send(arb, ext, data)
        else:
            import can  # deferred: python-can (CAN links only)
            self._bus.send(can.Message(arbitration_id=arb, is_extended_id=ext, data=data))

    def _log_msg(self, arb: int, ext: bool, data: bytes, rx: bool) -> None:
        if self._log is not None:
            import can  # deferred: python-can (CAN links only)
            self._log.on_message_received(can.Message(
                timestamp=time.time(), arbitration_id=arb, is_extended_id=ext, data=data,
                is_rx=rx, channel="can0"))

    _pending_apply = None

    _bus_was = None

    def _bus_error_frames(self) -> None:
        """virtual/socketcan: the controller's error frames (linux/can/error.h) on each change of
        the bus state, as a kernel with restart-ms reports them: passive, bus-off, restarted."""
        state = self._bus_fault()
        if state == self._bus_was or self._bus is None:
            return
        import can  # deferred: python-can (CAN links only)
        if state == "bus_off":
            arb, data = 0x40, bytes(8)                        # CAN_ERR_BUSOFF
        elif state == "passive":
            arb, data = 0x04, bytes([0, 0x20, 0, 0, 0, 0, 0, 0])  # CAN_ERR_CRTL, TX passive
        else:
            arb, data = 0x100, bytes(8)                       # CAN_ERR_RESTARTED
        self._bus_was = state
        self.error_frames_sent += 1
        self._bus.send(can.Message(arbitration_id=arb, is_error_frame=True, data=data))

    error_frames_sent = 0

    def tick(self, t_us: int) -> None:
        if self._bus is not None and (self.faults.bus_off or self.faults.error_bursts):
            self._bus_error_frames()
        before = self.next_tick_us()
        self.actuator.advance(t_us)
        if self._pending_apply is not None and self.next_tick_us() != before:
            self.targets.applied(self._pending_apply, before)
            self._pending_apply = None

    def next_tick_us(self) -> int:
        return self.actuator.next_tick_us

    def heat(self, delta_c: float) -> None:
        self.actuator.temperature_c = self.actuator.temperature_c + delta_c

    def disconnect(self) -> None:
        if self.pty is not None:
            self.pty.close()

    def close_link(self) -> None:
        self.targets.close()
        if self._log is not None:
            self._log.stop()
            self._log = None
        if self.pty is not None:
            self.pty.close()
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def status_text(self) -> str:
        a = self.actuator
        return (f"[can/{self.interface} {self.profile}] motor_mode={a.motor_mode} "
                f"angle={a.angle_deg:7.2f} deg rx={self.rx_frames} tx={self.tx_frames} "
                f"timeouts={a.timeouts}")

    def summary(self) -> dict:
        recs = self.targets.records
        apply = [((r["t_apply_us"] - r["t_rx_us"]) & 0xFFFFFFFF) / 1000 for r in recs
                 if r["t_apply_us"] is not None]
        return {"link": f"can:{self.interface}", "path": self.path, "profile": self.profile,
                "rx_frames": self.rx_frames, "tx_frames": self.tx_frames,
                "commands": self.actuator.commands, "ignored_frames": self.other_frames,
                "motor_timeouts": self.actuator.timeouts, "motor_mode": self.actuator.motor_mode,
                "slcan_errors": self._adapter.errors if self._adapter else 0,
                "bus_off_entries": self._adapter.bus_off_entries if self._adapter else 0,
                "refused_frames": self._adapter.refused_frames if self._adapter else 0,
                "error_frames_sent": self.error_frames_sent,
                "faults_injected": dict(self.faults.counts), "rx_to_apply_ms": percentiles(apply)}
