"""Protocol v1 over a serial port (a real UART or the simulator's pseudo-terminal)."""
from __future__ import annotations

import os
import struct
import time
from collections import OrderedDict

from gaitcast.errors import ConfigError
from gaitcast.link import protocol as P
from gaitcast.link.base import Link, LinkError
from gaitcast.clock import wire_diff_us, wire_us
from dataclasses import replace
import select

# Targets whose TELEMETRY has not arrived are forgotten (and counted lost) after this many.
_OUTSTANDING_MAX = 256


class UartLink(Link):
    kind = "uart"

    def __init__(self, port: str, baud: int = 921600, timeout_s: float = 0.5) -> None:
        super().__init__()
        import serial  # deferred: pyserial (UART links only)

        if baud <= 0:
            raise ConfigError(f"baud rate {baud} must be positive, e.g. uart:{port}@921600")
        self.port, self.baud, self.timeout_s = port, baud, timeout_s
        try:
            self._ser = serial.Serial(port, baud, timeout=0, write_timeout=0.05)
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"cannot open serial port {port}: {exc}. Check the path (for the "
                            "simulator: the --pty-link path it printed) and permissions") from None
        self._fd = self._ser.fileno()
        self._decoder = P.FrameDecoder()
        self._replies: list[tuple[int, object]] = []  # answers to blocking commands
        self._telemetry: list[P.Telemetry] = []
        self._outstanding: OrderedDict[int, int] = OrderedDict()  # seq -> host send time (us)
        self._seen = (0, 0, 0)

    # -- I/O
    def _write(self, frame: bytes) -> None:
        try:
            os.write(self._fd, frame)  # one syscall; a pty or UART driver buffers it
        except BlockingIOError:
            self.stats.error("io")
            raise LinkError(f"serial port {self.port} is not accepting data (output buffer full)")
        except OSError as exc:
            self.stats.error("io")
            raise LinkError(f"serial port {self.port} failed: {exc}") from None

    def _pump(self) -> None:
        try:
            data = os.read(self._fd, 65536)
        except BlockingIOError:
            return
        except OSError as exc:
            self.stats.error("io")
            raise LinkError(f"serial port {self.port} failed: {exc} (device disconnected?)") from None
        if not data:
            return
        t = wire_us()
        for cmd, payload in self._decoder.feed(data):
            try:
                reply = P.parse_reply(cmd, payload, t)
            except ValueError:
                self.stats.error("unknown_reply")
                continue
            self.stats.received += 1
            self.stats.heard()
            if isinstance(reply, P.Telemetry):
                sent = self._outstanding.pop(reply.seq, None)
                if sent is None:
                    self.stats.error("unmatched")
                else:
                    # The device answers in order: older targets still waiting were lost.
                    while self._outstanding and _older(next(iter(self._outstanding)), reply.seq):
                        self._outstanding.popitem(last=False)
                        self.stats.error("lost")
                    # One-way latency on a shared CLOCK_MONOTONIC: device receive - host send.
                    lat = wire_diff_us(reply.t_rx_us, sent)
                    self.stats.latencies_us.append(lat)
                    reply = _with_latency(reply, lat)
                self._telemetry.append(reply)
            elif isinstance(reply, P.Nack) and reply.cmd == P.SET_TARGET:
                # A NACK names no seq (it may answer a duplicate): the target it refused is
                # counted lost once a newer TELEMETRY arrives.
                self.stats.error(f"nack_{reply.reason}")
                self._replies.append((cmd, reply))
            else:
                self._replies.append((cmd, reply))
        d = self._decoder
        now = (d.crc_errors, d.frame_errors, d.garbage_bytes)
        for kind, a, b in zip(("crc", "frame", "garbage_bytes"), now, self._seen):
            self.stats.error(kind, a - b)
        self._seen = now

    def _request(self, cmd: int, payload: bytes, want: int, timeout_s: float | None = None):
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        self._replies.clear()
        self._write(P.build_frame(cmd, payload))
        self.stats.sent += 1
        deadline = time.monotonic() + timeout_s
        while True:
            self._pump()
            for i, (rcmd, reply) in enumerate(self._replies):
                if rcmd == want:
                    del self._replies[i]
                    return reply
                if rcmd == P.NACK and reply.cmd == cmd:
                    del self._replies[i]
                    raise LinkError(f"device refused {P.COMMAND_NAMES.get(cmd, cmd)}: {reply}")
            left = deadline - time.monotonic()
            if left <= 0:
                self.stats.error("timeout")
                raise LinkError(f"no answer to {P.COMMAND_NAMES.get(cmd, hex(cmd))} within "
                                f"{timeout_s * 1000:.0f} ms on {self.port}: is the device "
                                "(or gaitcast-sim) running and on this port?")
            select.select([self._fd], [], [], left)

    # -- commands
    def enable(self) -> P.Status:
        self._outstanding.clear()
        return self._request(P.ENABLE, b"", P.STATUS)

    def disable(self) -> P.Status:
        return self._request(P.DISABLE, b"", P.STATUS)

    def clear_faults(self) -> P.Status:
        return self._request(P.CLEAR_FAULTS, b"", P.STATUS)

    def get_status(self, timeout_s: float | None = None) -> P.Status:
        return self._request(P.GET_STATUS, b"", P.STATUS, timeout_s)

    def fileno(self) -> int:
        return self._fd

    def get_config(self) -> P.Config:
        return self._request(P.GET_CONFIG, b"", P.CONFIG)

    def set_config(self, config: P.Config | None = None, **fields) -> P.Config:
        cfg = self._merge_config(self.get_config() if config is None else config, config, fields)
        return self._request(P.SET_CONFIG, cfg.pack(), P.CONFIG)

    def ping(self) -> float:
        token = int.from_bytes(os.urandom(4), "big")
        t0 = time.monotonic()
        pong = self._request(P.PING, struct.pack(">I", token), P.PONG)
        rtt = time.monotonic() - t0
        if pong.token != token:
            raise LinkError(f"PONG token {pong.token:#x} does not match PING {token:#x}")
        return rtt

    def clock_offset_us(self, samples: int = 8) -> int:
        """device clock - host clock, from the PING with the shortest round trip (NTP-style:
        the device stamped its time about half-way through the round trip)."""
        best = None
        for _ in range(samples):
            token = int.from_bytes(os.urandom(4), "big")
            t0 = wire_us()
            pong = self._request(P.PING, struct.pack(">I", token), P.PONG)
            t1 = wire_us()
            rtt = wire_diff_us(t1, t0)
            off = wire_diff_us(pong.device_time_us, (t0 + rtt // 2) & 0xFFFFFFFF)
            if best is None or rtt < best[0]:
                best = (rtt, off)
        return best[1]

    # -- the 50 ms loop
    def send_target(self, angle_deg: float, velocity_dps: float = 0.0, t_emg_us: int | None = None,
                    flags: int = 0) -> int:
        seq = self.next_seq()
        t = wire_us()
        frame = P.build_frame(P.SET_TARGET, P.pack_target(
            seq, t if t_emg_us is None else t_emg_us, angle_deg, velocity_dps, flags))
        self._outstanding[seq] = t
        self.last_send_us = t
        while len(self._outstanding) > _OUTSTANDING_MAX:
            self._outstanding.popitem(last=False)
            self.stats.error("lost")
        self._write(frame)
        self.stats.sent += 1
        return seq

    def poll(self) -> list[P.Telemetry]:
        self._pump()
        out, self._telemetry = self._telemetry, []
        # NACKs to targets were counted in stats.errors; drop them from the command queue.
        self._replies = [r for r in self._replies if not (r[0] == P.NACK and r[1].cmd == P.SET_TARGET)]
        return out

    def close(self) -> None:
        try:
            self._ser.close()
        except Exception:  # closing a vanished port must not mask the original error
            pass


def _older(a: int, b: int) -> bool:
    """a is before b in 16-bit serial arithmetic."""
    return 0 < ((b - a) & 0xFFFF) < 0x8000


def _with_latency(t: P.Telemetry, lat: int) -> P.Telemetry:
    return replace(t, latency_us=lat)
