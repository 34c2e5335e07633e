"""Fault injection on the host -> device path, from the command line or the API.

Every fault acts where a real link would fail: a chunk of bytes (one host write, normally one frame)
is dropped, duplicated or delayed; single bytes are corrupted; the device goes silent (hears
nothing, answers nothing) for a while; the link disconnects; the joint heats up.
"""
from __future__ import annotations

import random
from dataclasses import dataclass, field, fields


class FaultError(ValueError):
    pass


@dataclass
class Faults:
    drop_rate: float = 0.0        # probability a received chunk (frame) is lost
    corrupt_rate: float = 0.0     # probability each received byte has one bit flipped
    duplicate_rate: float = 0.0   # probability a received chunk arrives twice
    latency_ms: float = 0.0       # extra delay before the device sees received bytes
    jitter_ms: float = 0.0        # uniform extra delay in [0, jitter_ms)
    silences: list[tuple[float, float]] = field(default_factory=list)  # (start_s, duration_s)
    disconnect_after_s: float | None = None
    temp_rise: tuple[float, float] | None = None  # (at_s, +degC)
    # CAN bus faults (docs/protocol.md, "Bus state and recovery"): (start_s, duration_s); a
    # duration of inf is a bus that never comes back.
    error_bursts: list[tuple[float, float]] = field(default_factory=list)  # error-passive
    bus_off: list[tuple[float, float]] = field(default_factory=list)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_rate", "corrupt_rate", "duplicate_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise FaultError(f"{name}={v} is not a probability: give a value in 0..1")
        for name in ("latency_ms", "jitter_ms"):
            if getattr(self, name) < 0:
                raise FaultError(f"{name} must be >= 0 ms")
        for name in ("silences", "error_bursts", "bus_off"):
            for start, dur in getattr(self, name):
                if start < 0 or not dur > 0:
                    raise FaultError(f"{name} ({start}, {dur}) needs start >= 0 s and duration > 0 s")
        self.rng = random.Random(self.seed)
        self.counts = {"dropped": 0, "corrupted_bytes": 0, "duplicated": 0, "delayed": 0,
                       "silenced": 0}

    @property
    def any(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self) if f.name != "seed")

    def silent(self, t_s: float) -> bool:
        return any(start <= t_s < start + dur for start, dur in self.silences)

    def error_burst(self, t_s: float) -> bool:
        return any(start <= t_s < start + dur for start, dur in self.error_bursts)

    def bus_off_at(self, t_s: float) -> bool:
        return any(start <= t_s < start + dur for start, dur in self.bus_off)

    def apply(self, data: bytes, t_s: float) -> list[tuple[bytes, float]]:
        """The chunks the device will see for a received chunk, each with its extra delay (s)."""
        if self.silent(t_s):
            self.counts["silenced"] += 1
            return []
        if self.drop_rate and self.rng.random() < self.drop_rate:
            self.counts["dropped"] += 1
            return []
        if self.corrupt_rate:
            buf = bytearray(data)
            for i in range(len(buf)):
                if self.rng.random() < self.corrupt_rate:
                    buf[i] ^= 1 << self.rng.randrange(8)
                    self.counts["corrupted_bytes"] += 1
            data = bytes(buf)
        delay = self.latency_ms / 1000.0
        if self.jitter_ms:
            delay += self.rng.random() * self.jitter_ms / 1000.0
        if delay:
            self.counts["delayed"] += 1
        out = [(data, delay)]
        if self.duplicate_rate and self.rng.random() < self.duplicate_rate:
            self.counts["duplicated"] += 1
            out.append((data, delay))
        return out


def _parse_pair(text: str, option: str, form: str, example: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise FaultError(f"{option} {text!r}: write {form}, e.g. {example}") from None
    return a, b


def parse_silence(text: str) -> tuple[float, float]:
    return _parse_pair(text, "--silence", "START_S:DURATION_S", "2.0:0.3")


def parse_temp_rise(text: str) -> tuple[float, float]:
    return _parse_pair(text, "--temp-rise", "AT_S:DEGREES", "1.0:70")


def parse_window(text: str, option: str) -> tuple[float, float]:
    """START_S:DURATION_S, DURATION_S may be 'inf' (never ends)."""
    return _parse_pair(text, option, "START_S:DURATION_S (DURATION_S may be inf)", "1.0:0.5")
