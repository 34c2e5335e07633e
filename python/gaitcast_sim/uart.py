"""The UART simulator: protocol v1 firmware core + emulated knee on a pty or a serial port."""
from __future__ import annotations

import time

from gaitcast_sim import _firmware
from gaitcast.clock import wire_us
from gaitcast_sim.faults import Faults
from gaitcast_sim.logs import FrameLog, TargetLog, percentiles
from gaitcast_sim.pty_link import PtyLink
from gaitcast_sim.runner import Runner
from gaitcast.link.protocol import FrameDecoder

TELEMETRY, NACK = 0x90, 0xEE


def _frames(data: bytes):
    """Split well-formed reply bytes from the firmware into frames (they are never garbled)."""
    i = 0
    while i + 2 <= len(data):
        n = data[i + 1] + 5
        yield data[i:i + n]
        i += n


class UartSimulator(Runner):
    name = "gaitcast-sim-uart"

    def __init__(self, pty_link: str | None = None, port: str | None = None, baud: int = 921600,
                 wire_time: bool = False, faults: Faults | None = None,
                 frame_log: str | None = None, target_log: str | None = None,
                 duration_s: float | None = None, status_line: bool = False,
                 start_angle_deg: float = 10.0, knee: dict | None = None) -> None:
        super().__init__(faults, duration_s, status_line)
        if baud <= 0:
            raise ValueError(f"baud rate {baud} must be positive, e.g. 921600")
        self.device = _firmware.UartDevice(wire_us(), start_angle_deg, knee or {})
        self.baud = baud
        self.byte_us = 10e6 / baud if wire_time else 0.0  # 8N1: 10 bits a byte
        self._serial = None
        if port:
            import serial  # an existing port: the simulator is the device end of a real cable  # deferred: pyserial (UART links only)
            self._serial = serial.Serial(port, baud, timeout=0)
            self.pty = None
            self.path = port
        else:
            self.pty = PtyLink(pty_link)
            self.path = self.pty.path
        self._rx_wire_free = 0
        self._tx_wire_free = 0
        self.frame_log = FrameLog(frame_log) if frame_log else None
        self.targets = TargetLog(target_log)
        self.replies = {"telemetry": 0, "nack": 0, "other": 0}
        self.transitions: list[tuple[int, int, int, int]] = []
        self.watchdog_notice_ms: list[float] = []
        self.nack_reasons: dict[int, int] = {}
        self._log_decoder = None
        if self.frame_log:
            self._log_decoder = FrameDecoder()

    # -- link
    def fileno(self):
        if self._serial is not None:
            return self._serial.fileno()
        return self.pty.fileno() if self.pty and self.pty.master >= 0 else None

    def _read(self) -> bytes:
        if self._serial is not None:
            return self._serial.read(self._serial.in_waiting or 1)
        return self.pty.read()

    def _write(self, data: bytes) -> None:
        if self.disconnected:
            return
        if self._serial is not None:
            self._serial.write(data)
        else:
            self.pty.write(data)

    def on_readable(self, t_us: int) -> None:
        data = self._read()
        if not data:
            return
        t_s = time.monotonic() - self.started_at
        for chunk, delay_s in self.faults.apply(data, t_s):
            due = self.unwrapped_now() + int(delay_s * 1e6)
            if self.byte_us:
                due = max(due, self._rx_wire_free) + int(len(chunk) * self.byte_us)
                self._rx_wire_free = due
            if due <= self.unwrapped_now():
                self._deliver(chunk, t_us)
            else:
                self.schedule(due, self._deliver_at_due, chunk)

    def _deliver_at_due(self, chunk: bytes) -> None:
        self._deliver(chunk, wire_us())

    def _deliver(self, chunk: bytes, t_us: int) -> None:
        self._advance(t_us)  # ticks due before these bytes run first
        if self._log_decoder is not None:
            for cmd, payload in self._log_decoder.feed(chunk):
                self.frame_log.write(t_us, "rx", cmd, bytes([cmd]) + payload)
        out = self.device.receive(chunk, t_us)
        self._note_transitions(t_us)
        if not out:
            return
        if self.faults.silent(time.monotonic() - self.started_at):
            return
        for fr in _frames(out):
            cmd = fr[2]
            if cmd == TELEMETRY:
                self.replies["telemetry"] += 1
                seq = int.from_bytes(fr[3:5], "big")
                self.targets.received(seq, int.from_bytes(fr[5:9], "big"),
                                      int.from_bytes(fr[9:13], "big"))
            elif cmd == NACK:
                self.replies["nack"] += 1
                self.nack_reasons[fr[4]] = self.nack_reasons.get(fr[4], 0) + 1
            else:
                self.replies["other"] += 1
            if self.frame_log:
                self.frame_log.write(t_us, "tx", cmd, fr)
        if self.byte_us:
            due = max(self.unwrapped_now(), self._tx_wire_free) + int(len(out) * self.byte_us)
            self._tx_wire_free = due
            self.schedule(due, self._write, out)
        else:
            self._write(out)

    def tick(self, t_us: int) -> None:
        self._advance(t_us)

    def _advance(self, t_us: int) -> None:
        for seq, t_apply in self.device.advance(t_us):
            self.targets.applied(seq, t_apply)
        self._note_transitions(t_us)

    def _note_transitions(self, t_seen_us: int) -> None:
        # (device time of the change, old, new, time the simulator loop saw it)
        for t, old, new in self.device.take_transitions():
            self.transitions.append((t, old, new, t_seen_us))
            if new == 2:  # SAFE: how late the loop noticed the watchdog
                self.watchdog_notice_ms.append(((t_seen_us - t) & 0xFFFFFFFF) / 1000)

    def next_tick_us(self) -> int:
        return self.device.next_tick_us

    def heat(self, delta_c: float) -> None:
        self.device.temperature_c = self.device.temperature_c + delta_c

    def disconnect(self) -> None:
        if self.pty:
            self.pty.close()
        elif self._serial is not None:
            self._serial.close()

    def close_link(self) -> None:
        self.targets.close()
        if self.frame_log:
            self.frame_log.close()
        if self.pty:
            self.pty.close()
        if self._serial is not None and self._serial.is_open:
            self._serial.close()

    # -- reporting
    def status_text(self) -> str:
        d = self.device
        c = d.counters
        state = ("IDLE", "ACTIVE", "SAFE", "FAULT")[d.state]
        return (f"[uart] {state:6s} faults=0x{d.faults:02X} angle={d.angle_deg:7.2f} deg "
                f"rx_ok={c['rx_ok']} crc={c['rx_crc_errors']} frame={c['rx_frame_errors']} "
                f"targets={c['targets_accepted']} wd_trips={c['watchdog_trips']}")

    def summary(self) -> dict:
        c = dict(self.device.counters)
        recs = self.targets.records
        emg_to_rx = [((r["t_rx_us"] - r["t_emg_us"]) & 0xFFFFFFFF) / 1000 for r in recs
                     if r["t_emg_us"] is not None]
        emg_to_rx = [x for x in emg_to_rx if x < 2 ** 31 / 1000]
        apply = [((r["t_apply_us"] - r["t_rx_us"]) & 0xFFFFFFFF) / 1000 for r in recs
                 if r["t_apply_us"] is not None]
        return {"link": "uart", "path": self.path, **c, "replies": dict(self.replies),
                "nack_reasons": dict(self.nack_reasons), "faults_injected": dict(self.faults.counts),
                "state": self.device.state, "fault_bits": self.device.faults,
                "t_emg_to_rx_ms": percentiles(emg_to_rx), "rx_to_apply_ms": percentiles(apply),
                "watchdog_notice_ms": percentiles(self.watchdog_notice_ms)}
