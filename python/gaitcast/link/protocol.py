"""Protocol v1 over UART (docs/protocol.md): framing, CRC-16/XMODEM, payloads, a streaming decoder.

Frame: 0xAA | LEN | CMD | PAYLOAD | CRC_HI | CRC_LO | 0xBB, LEN = len(CMD + PAYLOAD) in 1..64,
CRC-16/XMODEM over CMD + PAYLOAD, multi-byte fields big-endian. The decoder follows the firmware
core's algorithm (firmware/core/gc_frame.c): on a rejected candidate it drops only the head
byte and rescans, so it resynchronises after garbage and accepts frames split across reads.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

from gaitcast.limits import DEFAULT_LIMITS, Limits

HEAD, TAIL = 0xAA, 0xBB
MAX_LEN = 64  # CMD + PAYLOAD
OVERHEAD = 5

PING, ENABLE, DISABLE, CLEAR_FAULTS, GET_STATUS = 0x01, 0x02, 0x03, 0x04, 0x05
SET_TARGET, GET_CONFIG, SET_CONFIG = 0x10, 0x20, 0x21
PONG, STATUS, TELEMETRY, CONFIG, NACK = 0x81, 0x82, 0x90, 0xA1, 0xEE

COMMAND_NAMES = {
    PING: "PING", ENABLE: "ENABLE", DISABLE: "DISABLE", CLEAR_FAULTS: "CLEAR_FAULTS",
    GET_STATUS: "GET_STATUS", SET_TARGET: "SET_TARGET", GET_CONFIG: "GET_CONFIG",
    SET_CONFIG: "SET_CONFIG", PONG: "PONG", STATUS: "STATUS", TELEMETRY: "TELEMETRY",
    CONFIG: "CONFIG", NACK: "NACK",
}

class DeviceState(IntEnum):
    """The device's state byte in STATUS and TELEMETRY (docs/protocol.md)."""
    IDLE = 0
    ACTIVE = 1
    SAFE = 2
    FAULT = 3


class DeviceFault(IntFlag):
    """The device's fault bits in STATUS and TELEMETRY (docs/protocol.md)."""
    WATCHDOG = 1 << 0
    JOINT_CLAMP = 1 << 1
    RATE_CLAMP = 1 << 2
    LINK_ERRORS = 1 << 3
    OVER_TEMPERATURE = 1 << 4
    TRACKING_ERROR = 1 << 5


IDLE, ACTIVE, SAFE, FAULT = DeviceState.IDLE, DeviceState.ACTIVE, DeviceState.SAFE, DeviceState.FAULT
STATE_NAMES = {s.value: s.name for s in DeviceState}
FAULT_WATCHDOG, FAULT_JOINT_CLAMP, FAULT_RATE_CLAMP = DeviceFault.WATCHDOG, DeviceFault.JOINT_CLAMP, DeviceFault.RATE_CLAMP
FAULT_LINK, FAULT_OVER_TEMP, FAULT_TRACKING = DeviceFault.LINK_ERRORS, DeviceFault.OVER_TEMPERATURE, DeviceFault.TRACKING_ERROR
FAULT_NAMES = {f.value: f.name.lower() for f in DeviceFault}


def state_name(state: int) -> str:
    try:
        return DeviceState(int(state)).name
    except ValueError:
        return f"unknown({state})"


def fault_names(faults: int) -> list[str]:
    return [f.name.lower() for f in DeviceFault if int(faults) & f]

NACK_UNKNOWN_CMD, NACK_BAD_LENGTH, NACK_NOT_ENABLED, NACK_OUT_OF_RANGE, NACK_STALE_SEQ = 1, 2, 3, 4, 5
NACK_NAMES = {1: "unknown command", 2: "bad length", 3: "not enabled / wrong state",
              4: "out of range", 5: "stale sequence number"}

_TARGET = struct.Struct(">HIhhB")        # seq, t_emg_us, angle 0.01 deg, velocity 0.01 deg/s, flags
_CONFIG = struct.Struct(">HhhH")         # watchdog_ms, min, max (0.01 deg), max_rate (0.01 deg/s)
_PONG = struct.Struct(">II")
_STATUS = struct.Struct(">BBHHHI")
_TELEMETRY = struct.Struct(">HIIhhhBB")
_NACK = struct.Struct(">BB")


def crc16_xmodem(data: bytes, crc: int = 0) -> int:
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def build_frame(cmd: int, payload: bytes = b"") -> bytes:
    if not 0 <= cmd <= 0xFF:
        raise ValueError(f"command {cmd!r} is not a byte (0..255)")
    if len(payload) > MAX_LEN - 1:
        raise ValueError(f"payload of {len(payload)} bytes exceeds the protocol's 63-byte maximum")
    body = bytes([cmd]) + bytes(payload)
    crc = crc16_xmodem(body)
    return bytes([HEAD, len(body)]) + body + bytes([crc >> 8, crc & 0xFF, TAIL])


def centi(x: float) -> int:
    """Degrees (or N m) to the wire's signed 0.01 units, saturated to int16."""
    return max(-32768, min(32767, round(x * 100.0)))


# ---- payloads -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Config:
    """SET_CONFIG / GET_CONFIG payload; the angle and rate defaults are `gaitcast.limits.DEFAULT_LIMITS`."""
    watchdog_ms: int = 150
    min_angle_deg: float = DEFAULT_LIMITS.min_deg
    max_angle_deg: float = DEFAULT_LIMITS.max_deg
    max_rate_dps: float = DEFAULT_LIMITS.max_rate_deg_s

    @classmethod
    def from_limits(cls, limits: Limits, watchdog_ms: int = 150) -> "Config":
        limits.check_device()
        return cls(watchdog_ms, limits.min_deg, limits.max_deg, limits.max_rate_deg_s)

    @property
    def limits(self) -> Limits:
        return Limits(self.min_angle_deg, self.max_angle_deg, self.max_rate_dps)

    def pack(self) -> bytes:
        return _CONFIG.pack(self.watchdog_ms, centi(self.min_angle_deg), centi(self.max_angle_deg),
                            max(0, min(65535, round(self.max_rate_dps * 100))))

    @classmethod
    def unpack(cls, payload: bytes) -> "Config":
        w, lo, hi, rate = _CONFIG.unpack(payload)
        return cls(w, lo / 100.0, hi / 100.0, rate / 100.0)


@dataclass(frozen=True)
class Status:
    state: int
    faults: int
    rx_ok: int
    rx_crc_errors: int
    rx_frame_errors: int
    device_time_us: int

    @property
    def state_name(self) -> str:
        return STATE_NAMES.get(self.state, f"unknown({self.state})")

    @classmethod
    def unpack(cls, payload: bytes) -> "Status":
        return cls(*_STATUS.unpack(payload))


@dataclass(frozen=True)
class Telemetry:
    """One device answer to a target. t_rx_us is None where the link has no device clock (CAN)."""
    seq: int
    t_emg_us: int | None
    t_rx_us: int | None
    angle_deg: float
    velocity_dps: float
    torque_nm: float
    state: int
    faults: int
    t_host_rx_us: int = 0  # host monotonic time (mod 2^32) when the answer was read
    latency_us: int | None = None  # one-way send -> device receive (UART) or round trip (CAN)

    @classmethod
    def unpack(cls, payload: bytes, t_host_rx_us: int = 0) -> "Telemetry":
        seq, t_emg, t_rx, a, v, t, state, faults = _TELEMETRY.unpack(payload)
        return cls(seq, t_emg, t_rx, a / 100.0, v / 100.0, t / 100.0, state, faults, t_host_rx_us)


@dataclass(frozen=True)
class Pong:
    token: int
    device_time_us: int


@dataclass(frozen=True)
class Nack:
    cmd: int
    reason: int

    def __str__(self) -> str:
        name = COMMAND_NAMES.get(self.cmd, f"0x{self.cmd:02X}")
        return f"NACK {name}: {NACK_NAMES.get(self.reason, f'reason {self.reason}')}"


def pack_target(seq: int, t_emg_us: int, angle_deg: float, velocity_dps: float, flags: int) -> bytes:
    return _TARGET.pack(seq & 0xFFFF, t_emg_us & 0xFFFFFFFF, centi(angle_deg), centi(velocity_dps),
                        flags & 0xFF)


def unpack_target(payload: bytes) -> tuple[int, int, float, float, int]:
    seq, t_emg, a, v, flags = _TARGET.unpack(payload)
    return seq, t_emg, a / 100.0, v / 100.0, flags


_REPLY_SIZES = {PONG: _PONG.size, STATUS: _STATUS.size, TELEMETRY: _TELEMETRY.size,
                CONFIG: _CONFIG.size, NACK: _NACK.size}


def parse_reply(cmd: int, payload: bytes, t_host_rx_us: int = 0):
    """Device -> host payload as an object; ValueError for an unknown command or a bad length."""
    size = _REPLY_SIZES.get(cmd)
    if size is None:
        raise ValueError(f"unknown device command 0x{cmd:02X}")
    if len(payload) != size:
        raise ValueError(f"{COMMAND_NAMES[cmd]} payload has {len(payload)} bytes, expected {size}")
    if cmd == TELEMETRY:
        return Telemetry.unpack(payload, t_host_rx_us)
    if cmd == STATUS:
        return Status.unpack(payload)
    if cmd == CONFIG:
        return Config.unpack(payload)
    if cmd == PONG:
        return Pong(*_PONG.unpack(payload))
    return Nack(*_NACK.unpack(payload))


# ---- decoder --------------------------------------------------------------------------------

class FrameDecoder:
    """Streaming decoder: feed() any bytes, get complete (cmd, payload) frames; never blocks.

    Counters (cumulative): frames_ok, crc_errors, frame_errors (LEN outside 1..64 or bad tail),
    garbage_bytes (skipped while looking for a head byte).
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames_ok = 0
        self.crc_errors = 0
        self.frame_errors = 0
        self.garbage_bytes = 0

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        self._buf += data
        out: list[tuple[int, bytes]] = []
        buf = self._buf
        while True:
            start = buf.find(HEAD)
            if start < 0:
                self.garbage_bytes += len(buf)
                buf.clear()
                break
            if start:
                self.garbage_bytes += start
                del buf[:start]
            if len(buf) < 2:
                break
            length = buf[1]
            if not 1 <= length <= MAX_LEN:
                self.frame_errors += 1
                del buf[:1]
                continue
            total = length + OVERHEAD
            if len(buf) < total:
                break
            if buf[total - 1] != TAIL:
                self.frame_errors += 1
                del buf[:1]
                continue
            body = bytes(buf[2:2 + length])
            crc = crc16_xmodem(body)
            if buf[2 + length] != crc >> 8 or buf[3 + length] != crc & 0xFF:
                self.crc_errors += 1
                del buf[:1]
                continue
            out.append((body[0], body[1:]))
            self.frames_ok += 1
            del buf[:total]
        return out

    @property
    def pending(self) -> int:
        return len(self._buf)
