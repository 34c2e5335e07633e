"""MIT mode of AK-series actuators over CAN: scaling, packing, profiles and motor ranges as data.

Profiles (docs/protocol.md, "CAN"):
- ``legacy`` (mini-cheetah firmware, TMotor AK v1/v2): standard 11-bit ID = motor ID; command
  p16 v12 kp12 kd12 t12, position first; reply on ID 0: id, p16, v12, i12 [+ temperature + 40,
  error] (6 or 8 bytes).
- ``cubemars_v3`` (AK manual V3.0.1 sections 4.2-4.3): extended ID (8 << 8) | motor ID, Kp first;
  reply is the 8-byte upload message on extended ID (0x29 << 8) | motor ID: int16 position
  0.1 deg, int16 speed 10 ERPM, int16 current 0.01 A, int8 temperature, u8 error.

Scaling: clamp to [min, max], u = round((x - min)(2^n - 1)/(max - min)); x = u (max - min)/(2^n - 1)
+ min: the same span both ways, so min -> 0 and max -> 2^n - 1 exactly (no overflow at max).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gaitcast.errors import ConfigError

PROFILES = ("legacy", "cubemars_v3")
MIT_MODE_ID = 8
UPLOAD_MODE_ID = 0x29
ENTER = bytes([0xFF] * 7 + [0xFC])
EXIT = bytes([0xFF] * 7 + [0xFD])
ZERO = bytes([0xFF] * 7 + [0xFE])


@dataclass(frozen=True)
class MotorRange:
    """Field ranges of one motor model (SI units at the actuator's output)."""
    p_min: float
    p_max: float
    v_min: float
    v_max: float
    t_min: float
    t_max: float
    kp_min: float = 0.0
    kp_max: float = 500.0
    kd_min: float = 0.0
    kd_max: float = 5.0
    pole_pairs: float = 21.0     # cubemars_v3 upload message: speed in electrical RPM
    gear_ratio: float = 9.0      # the actuator's internal reduction
    kt_nm_per_a: float = 0.091 * 9.0  # output torque per phase amp (nominal; set your own)

    def check(self) -> "MotorRange":
        for lo, hi, name in ((self.p_min, self.p_max, "position"), (self.v_min, self.v_max, "velocity"),
                             (self.t_min, self.t_max, "torque"), (self.kp_min, self.kp_max, "Kp"),
                             (self.kd_min, self.kd_max, "Kd")):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(f"motor {name} range [{lo}, {hi}] is empty or not finite: "
                                  "give min < max")
        return self


# Ranges per model, as published for MIT mode (legacy firmware tables; V3 manual tables).
MOTORS: dict[str, MotorRange] = {
    "AK80-9": MotorRange(-12.5, 12.5, -50.0, 50.0, -18.0, 18.0, pole_pairs=21, gear_ratio=9),
    "AK60-6": MotorRange(-12.5, 12.5, -45.0, 45.0, -15.0, 15.0, pole_pairs=14, gear_ratio=6,
                         kt_nm_per_a=0.078 * 6),
    "AK70-10": MotorRange(-12.5, 12.5, -50.0, 50.0, -25.0, 25.0, pole_pairs=21, gear_ratio=10,
                          kt_nm_per_a=0.095 * 10),
    "AK10-9": MotorRange(-12.5, 12.5, -50.0, 50.0, -65.0, 65.0, pole_pairs=21, gear_ratio=9,
                         kt_nm_per_a=0.16 * 9),
}


def motor_range(model: str, **custom: float) -> MotorRange:
    """A model's range, optionally overridden field by field (e.g. ``t_max=12``); "custom" needs
    all six position/velocity/torque bounds."""
    if model == "custom":
        need = ("p_min", "p_max", "v_min", "v_max", "t_min", "t_max")
        missing = [k for k in need if k not in custom]
        if missing:
            raise ConfigError(f"custom motor range needs {', '.join(missing)}")
        return MotorRange(**custom).check()
    if model not in MOTORS:
        raise ConfigError(f"unknown motor model {model!r}: choose one of {', '.join(MOTORS)} or "
                          "'custom' with explicit ranges")
    try:
        return replace(MOTORS[model], **custom).check()
    except TypeError as exc:
        raise ConfigError(f"bad motor range override: {exc}") from None


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    top = (1 << bits) - 1
    if not x > lo:  # also NaN
        x = lo
    if x > hi:
        x = hi
    return min(top, math.floor((x - lo) * top / (hi - lo) + 0.5))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def _check_profile(profile: str) -> None:
    if profile not in PROFILES:
        raise ConfigError(f"unknown CAN profile {profile!r}: choose one of {', '.join(PROFILES)}")


def cmd_id(profile: str, motor_id: int) -> tuple[int, bool]:
    """(arbitration ID, is_extended) of commands to the motor."""
    _check_profile(profile)
    return ((MIT_MODE_ID << 8) | motor_id, True) if profile == "cubemars_v3" else (motor_id, False)


def reply_id(profile: str, motor_id: int) -> tuple[int, bool]:
    _check_profile(profile)
    return ((UPLOAD_MODE_ID << 8) | motor_id, True) if profile == "cubemars_v3" else (0, False)


def pack_command(profile: str, r: MotorRange, p: float, v: float, kp: float, kd: float,
                 t: float) -> bytes:
    _check_profile(profile)
    P = float_to_uint(p, r.p_min, r.p_max, 16)
    V = float_to_uint(v, r.v_min, r.v_max, 12)
    KP = float_to_uint(kp, r.kp_min, r.kp_max, 12)
    KD = float_to_uint(kd, r.kd_min, r.kd_max, 12)
    T = float_to_uint(t, r.t_min, r.t_max, 12)
    if profile == "cubemars_v3":
        return bytes([KP >> 4, ((KP & 0xF) << 4) | (KD >> 8), KD & 0xFF, P >> 8, P & 0xFF,
                      V >> 4, ((V & 0xF) << 4) | (T >> 8), T & 0xFF])
    return bytes([P >> 8, P & 0xFF, V >> 4, ((V & 0xF) << 4) | (KP >> 8), KP & 0xFF,
                  KD >> 4, ((KD & 0xF) << 4) | (T >> 8), T & 0xFF])


def unpack_command(profile: str, r: MotorRange, d: bytes) -> tuple[float, float, float, float, float]:
    _check_profile(profile)
    if len(d) != 8:
        raise ValueError(f"MIT command has {len(d)} bytes, expected 8")
    if profile == "cubemars_v3":
        KP, KD = (d[0] << 4) | (d[1] >> 4), ((d[1] & 0xF) << 8) | d[2]
        P, V, T = (d[3] << 8) | d[4], (d[5] << 4) | (d[6] >> 4), ((d[6] & 0xF) << 8) | d[7]
    else:
        P, V = (d[0] << 8) | d[1], (d[2] << 4) | (d[3] >> 4)
        KP, KD = ((d[3] & 0xF) << 8) | d[4], (d[5] << 4) | (d[6] >> 4)
        T = ((d[6] & 0xF) << 8) | d[7]
    return (uint_to_float(P, r.p_min, r.p_max, 16), uint_to_float(V, r.v_min, r.v_max, 12),
            uint_to_float(KP, r.kp_min, r.kp_max, 12), uint_to_float(KD, r.kd_min, r.kd_max, 12),
            uint_to_float(T, r.t_min, r.t_max, 12))


@dataclass(frozen=True)
class MotorReply:
    motor_id: int | None
    p: float
    v: float
    t: float
    temperature_c: float | None
    error: int


def unpack_reply(profile: str, r: MotorRange, d: bytes) -> MotorReply:
    _check_profile(profile)
    if profile == "cubemars_v3":
        if len(d) != 8:
            raise ValueError(f"cubemars_v3 upload message has {len(d)} bytes, expected 8")
        p, v, i = (int.from_bytes(d[k:k + 2], "big", signed=True) for k in (0, 2, 4))
        temp = d[6] - 256 if d[6] > 127 else d[6]
        return MotorReply(None, math.radians(p / 10.0),
                          v * 10.0 * 2 * math.pi / 60.0 / (r.gear_ratio * r.pole_pairs),
                          i / 100.0 * r.kt_nm_per_a, float(temp), d[7])
    if len(d) not in (6, 8):
        raise ValueError(f"legacy MIT reply has {len(d)} bytes, expected 6 or 8")
    P, V = (d[1] << 8) | d[2], (d[3] << 4) | (d[4] >> 4)
    I = ((d[4] & 0xF) << 8) | d[5]
    return MotorReply(d[0], uint_to_float(P, r.p_min, r.p_max, 16),
                      uint_to_float(V, r.v_min, r.v_max, 12), uint_to_float(I, r.t_min, r.t_max, 12),
                      float(d[6] - 40) if len(d) == 8 else None, d[7] if len(d) == 8 else 0)


def pack_reply(profile: str, r: MotorRange, motor_id: int, p: float, v: float, t: float,
               temperature_c: float = 25.0, error: int = 0, long: bool = True) -> bytes:
    """The actuator's answer (used by tests; the simulator packs it in C)."""
    _check_profile(profile)
    if profile == "cubemars_v3":
        def s16(x: float) -> bytes:
            return max(-32768, min(32767, math.floor(x + 0.5))).to_bytes(2, "big", signed=True)
        erpm = v * 60.0 / (2 * math.pi) * r.gear_ratio * r.pole_pairs
        temp = max(-128, min(127, math.floor(temperature_c + 0.5)))
        return (s16(math.degrees(p) * 10.0) + s16(erpm / 10.0) + s16(t / r.kt_nm_per_a * 100.0)
                + bytes([temp & 0xFF, error & 0xFF]))
    P = float_to_uint(p, r.p_min, r.p_max, 16)
    V = float_to_uint(v, r.v_min, r.v_max, 12)
    I = float_to_uint(t, r.t_min, r.t_max, 12)
    out = bytes([motor_id & 0xFF, P >> 8, P & 0xFF, V >> 4, ((V & 0xF) << 4) | (I >> 8), I & 0xFF])
    if long:
        out += bytes([max(0, min(255, math.floor(temperature_c + 0.5) + 40)), error & 0xFF])
    return out


@dataclass(frozen=True)
class KneeMapping:
    """Knee angle <-> motor position: motor_rad = gear_ratio * radians(knee_deg) + offset_rad."""
    gear_ratio: float = 1.0
    offset_rad: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gear_ratio) and self.gear_ratio != 0):
            raise ConfigError(f"gear ratio {self.gear_ratio} must be finite and non-zero")

    def to_motor(self, knee_deg: float) -> float:
        return self.gear_ratio * math.radians(knee_deg) + self.offset_rad

    def to_knee(self, motor_rad: float) -> float:
        return math.degrees((motor_rad - self.offset_rad) / self.gear_ratio)

    def vel_to_motor(self, knee_dps: float) -> float:
        return self.gear_ratio * math.radians(knee_dps)

    def vel_to_knee(self, motor_rad_s: float) -> float:
        return math.degrees(motor_rad_s / self.gear_ratio)

    def torque_to_knee(self, motor_nm: float) -> float:
        return motor_nm * self.gear_ratio
