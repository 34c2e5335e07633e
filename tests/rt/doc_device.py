"""A protocol-v1 device written from docs/protocol.md alone, on a pseudo-terminal.

It uses neither the firmware core nor gaitcast.link: framing, CRC-16/XMODEM, the decoder rules
(§1, §5), the commands, replies, NACK reasons, states, clamps and watchdog (§2, §3) are coded again
here from the document's words, so two hosts that agree with the firmware core but not with the
document are caught by it. The joint is ideal: its measured angle is the controller's setpoint,
which moves toward the latest target at no more than max_rate (§2 "The device never jumps").

Every valid frame the device receives is recorded (`received`), with the device time of its
receipt and the answer it got, so a test can compare what two hosts sent.
"""
from __future__ import annotations

import os
import select
import struct
import threading
import time
import tty
from dataclasses import dataclass, field

# §2 command codes
PING, ENABLE, DISABLE, CLEAR_FAULTS, GET_STATUS = 0x01, 0x02, 0x03, 0x04, 0x05
SET_TARGET, GET_CONFIG, SET_CONFIG = 0x10, 0x20, 0x21
PONG, STATUS, TELEMETRY, CONFIG, NACK = 0x81, 0x82, 0x90, 0xA1, 0xEE
NAMES = {PING: "PING", ENABLE: "ENABLE", DISABLE: "DISABLE", CLEAR_FAULTS: "CLEAR_FAULTS",
         GET_STATUS: "GET_STATUS", SET_TARGET: "SET_TARGET", GET_CONFIG: "GET_CONFIG", SET_CONFIG: "SET_CONFIG"}
# exact payload sizes, else NACK 2
SIZES = {PING: 4, ENABLE: 0, DISABLE: 0, CLEAR_FAULTS: 0, GET_STATUS: 0, SET_TARGET: 11, GET_CONFIG: 0, SET_CONFIG: 8}
WATCHDOG_TRIP = 0x100        # not a command: marks in `received` where the watchdog took ACTIVE to SAFE
NAMES[WATCHDOG_TRIP] = "WATCHDOG_TRIP"
IDLE, ACTIVE, SAFE, FAULT = 0, 1, 2, 3
BIT_WATCHDOG, BIT_JOINT, BIT_RATE, BIT_LINK = 1, 2, 4, 8


def crc16(data: bytes) -> int:
    """CRC-16/XMODEM as §1 states it: poly 0x1021, init 0, no reflection, no final XOR."""
    c = 0
    for b in data:
        c ^= b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
    return c


def encode(cmd: int, payload: bytes = b"") -> bytes:
    body = bytes([cmd]) + payload
    c = crc16(body)
    return bytes([0xAA, len(body)]) + body + bytes([c >> 8, c & 0xFF, 0xBB])


def device_us() -> int:
    # §4: on one machine the device shares CLOCK_MONOTONIC with the host, microseconds mod 2^32
    return time.monotonic_ns() // 1000 & 0xFFFFFFFF


@dataclass
class Received:
    t_us: int            # device time at receipt
    cmd: int
    payload: bytes
    answer: int          # the answer's command code
    nack_reason: int = 0

    @property
    def name(self) -> str:
        return NAMES.get(self.cmd, f"0x{self.cmd:02X}")


@dataclass
class Config:
    watchdog_ms: int = 150
    min_angle: int = -500       # 0.01 deg
    max_angle: int = 12000
    max_rate: int = 60000       # 0.01 deg/s


@dataclass
class DocDevice:
    """Serve protocol v1 on a pty; `path` is the port a host opens."""
    start_angle_deg: float = 20.0
    received: list[Received] = field(default_factory=list)
    crc_errors: int = 0
    frame_errors: int = 0
    garbage_bytes: int = 0

    def __post_init__(self):
        self.cfg = Config()
        self.state = IDLE
        self.faults = 0
        self.rx_ok = 0
        self.angle = self.start_angle_deg * 100.0     # measured = setpoint, 0.01 deg
        self.target = self.angle
        self.last_seq = None                          # None: the window is reset (after ENABLE)
        self.last_target = None                       # (angle 0.01 deg, device time us)
        self.last_accept_us = 0
        self.tick_us = device_us()
        self._buf = bytearray()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._thread = threading.Thread(target=self._serve, daemon=True)

    # -- lifecycle -----------------------------------------------------------------------------
    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(2)
        os.close(self._master)
        os.close(self._slave)   # held open by us so a host closing its end does not EIO the master

    def _serve(self):
        while not self._stop.is_set():
            r = select.select([self._master], [], [], 0.001)[0]
            with self._lock:
                self._advance(device_us())
                if r:
                    try:
                        data = os.read(self._master, 4096)
                    except OSError:
                        continue
                    self._buf += data
                    self._decode(device_us())

    # -- §3: the 1 kHz controller and the watchdog, caught up to `now` ----------------------
    def _advance(self, now: int):
        ticks = ((now - self.tick_us) & 0xFFFFFFFF) // 1000
        if ticks <= 0 or ticks > 1 << 30:
            return
        self.tick_us = (self.tick_us + ticks * 1000) & 0xFFFFFFFF
        if self.state == ACTIVE:
            step = self.cfg.max_rate / 1000.0 * ticks
            d = self.target - self.angle
            self.angle += max(-step, min(step, d))
            since = (self.tick_us - self.last_accept_us) & 0xFFFFFFFF
            if since > self.cfg.watchdog_ms * 1000:
                self.state, self.faults = SAFE, self.faults | BIT_WATCHDOG
                self.received.append(Received(self.tick_us, WATCHDOG_TRIP, b"", 0))

    # -- §5: the decoder ----------------------------------------------------------------------
    def _decode(self, now: int):
        b = self._buf
        while True:
            i = b.find(0xAA)
            if i < 0:
                self.garbage_bytes += len(b)
                b.clear()
                return
            self.garbage_bytes += i
            del b[:i]
            if len(b) < 2:
                return
            n = b[1]
            if n == 0 or n > 64:
                self._link_error("frame")
                del b[:1]
                continue
            if len(b) < n + 5:
                return
            if b[n + 4] != 0xBB:
                self._link_error("frame")
                del b[:1]
                continue
            body = bytes(b[2:2 + n])
            if crc16(body) != (b[2 + n] << 8 | b[3 + n]):
                self._link_error("crc")
                del b[:1]
                continue
            del b[:n + 5]
            self.rx_ok = (self.rx_ok + 1) & 0xFFFF
            self._handle(now, body[0], body[1:])

    def _link_error(self, kind: str):
        if kind == "crc":
            self.crc_errors += 1
        else:
            self.frame_errors += 1
        self.faults |= BIT_LINK

    # -- §2: commands ---------------------------------------------------------------------------
    def _reply(self, now: int, cmd: int, payload: bytes, answer: int, body: bytes, reason: int = 0):
        self.received.append(Received(now, cmd, payload, answer, reason))
        os.write(self._master, encode(answer, body))

    def _nack(self, now, cmd, payload, reason):
        self._reply(now, cmd, payload, NACK, bytes([cmd, reason]), reason)

    def _status(self, now):
        return struct.pack(">BBHHHI", self.state, self.faults, self.rx_ok, self.crc_errors & 0xFFFF,
                           self.frame_errors & 0xFFFF, now)

    def _config(self):
        c = self.cfg
        return struct.pack(">HhhH", c.watchdog_ms, c.min_angle, c.max_angle, c.max_rate)

    def _handle(self, now: int, cmd: int, p: bytes):
        if cmd not in SIZES:
            return self._nack(now, cmd, p, 1)
        if len(p) != SIZES[cmd]:
            return self._nack(now, cmd, p, 2)
        if cmd == PING:
            return self._reply(now, cmd, p, PONG, p + struct.pack(">I", now))
        if cmd == ENABLE:
            if self.state in (SAFE, FAULT):
                return self._nack(now, cmd, p, 3)
            if not self.cfg.min_angle <= self.angle <= self.cfg.max_angle:
                return self._nack(now, cmd, p, 4)
            self.state, self.last_seq, self.last_target = ACTIVE, None, None
            self.target, self.last_accept_us = self.angle, now
            return self._reply(now, cmd, p, STATUS, self._status(now))
        if cmd == DISABLE:
            if self.state == ACTIVE:
                self.state = IDLE
            return self._reply(now, cmd, p, STATUS, self._status(now))
        if cmd == CLEAR_FAULTS:
            self.faults = 0
            if self.state in (SAFE, FAULT):
                self.state = IDLE
            return self._reply(now, cmd, p, STATUS, self._status(now))
        if cmd == GET_STATUS:
            return self._reply(now, cmd, p, STATUS, self._status(now))
        if cmd == GET_CONFIG:
            return self._reply(now, cmd, p, CONFIG, self._config())
        if cmd == SET_CONFIG:
            if self.state != IDLE:
                return self._nack(now, cmd, p, 3)
            wd, lo, hi, rate = struct.unpack(">HhhH", p)
            if not (10 <= wd <= 10000 and lo < hi and -1000 <= lo and hi <= 15000 and rate >= 100):
                return self._nack(now, cmd, p, 4)
            self.cfg = Config(wd, lo, hi, rate)
            return self._reply(now, cmd, p, CONFIG, self._config())
        return self._set_target(now, p)

    def _set_target(self, now: int, p: bytes):
        if self.state != ACTIVE:
            return self._nack(now, SET_TARGET, p, 3)
        seq, t_emg, angle, vel, _flags = struct.unpack(">HIhhB", p)   # flags: ignored by a v1 device
        if self.last_seq is not None and not 0 < (seq - self.last_seq) & 0xFFFF < 0x8000:
            return self._nack(now, SET_TARGET, p, 5)
        c = self.cfg
        clamp = 0
        a = float(angle)
        if a < c.min_angle or a > c.max_angle:
            a, clamp = min(max(a, c.min_angle), c.max_angle), clamp | BIT_JOINT
        if abs(vel) > c.max_rate:
            vel, clamp = max(-c.max_rate, min(c.max_rate, vel)), clamp | BIT_RATE
        ref, t_ref = (self.angle, now) if self.last_target is None else self.last_target
        dt_s = max(((now - t_ref) & 0xFFFFFFFF) / 1e6, 1e-3)
        reach = c.max_rate * dt_s
        if abs(a - ref) > reach:
            a, clamp = ref + (reach if a > ref else -reach), clamp | BIT_RATE
        self.last_seq, self.last_target, self.last_accept_us, self.target = seq, (a, now), now, a
        self.faults = (self.faults & ~(BIT_JOINT | BIT_RATE)) | clamp
        meas = int(round(self.angle))
        body = struct.pack(">HIIhhhBB", seq, t_emg, now, meas, 0, 0, self.state, self.faults)
        return self._reply(now, SET_TARGET, p, TELEMETRY, body)

    # -- what tests read --------------------------------------------------------------------------
    def frames(self) -> list[Received]:
        with self._lock:
            return list(self.received)
