"""The joint's limits, named once: the bundle, the host protocol and the firmware all map to `Limits`.

Defaults (`DEFAULT_LIMITS`), and why:
- min -5 deg: knee orthoses stop extension at 0 deg; a few degrees below zero leave room for
  goniometer offset and soft-tissue hyperextension so a straight knee is not clamped as a fault.
- max 120 deg: the flexion stop of common knee orthoses; level walking needs about 70 deg, stairs and
  sitting down about 100-110 deg.
- max rate 600 deg/s: brisk walking reaches 400-500 deg/s of knee velocity in swing; 600 leaves
  headroom without letting the actuator snap. It also fits the wire's 16-bit 0.01 deg/s field
  (at most 655.35 deg/s).

`DEVICE_BOUNDS` are the firmware's hard bounds (`gc_config_limits_default` in firmware/core): a
configuration outside them is refused by the device, so it is refused here first.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from gaitcast.errors import ConfigError

# Wire units (docs/protocol.md, SET_CONFIG): int16 0.01 deg for angles, uint16 0.01 deg/s for the rate.
CENTI = 100.0
_WIRE_RATE_MAX_DEG_S = 65535 / CENTI


@dataclass(frozen=True)
class Limits:
    """Joint limits in degrees and degrees per second."""
    min_deg: float
    max_deg: float
    max_rate_deg_s: float

    def __post_init__(self):
        for name in ("min_deg", "max_deg", "max_rate_deg_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"limits: {name} must be a finite number of degrees, got {v!r}")
        if not self.min_deg < self.max_deg:
            raise ConfigError(f"limits: min_deg ({self.min_deg}) must be below max_deg ({self.max_deg})")
        if self.max_rate_deg_s <= 0:
            raise ConfigError(f"limits: max_rate_deg_s must be > 0, got {self.max_rate_deg_s}")

    # ---- the bundle's manifest ("safety" block)
    def to_manifest(self) -> dict:
        return {"min_angle_deg": float(self.min_deg), "max_angle_deg": float(self.max_deg),
                "max_rate_deg_s": float(self.max_rate_deg_s)}

    @classmethod
    def from_manifest(cls, safety: dict) -> "Limits":
        missing = [k for k in ("min_angle_deg", "max_angle_deg", "max_rate_deg_s") if k not in safety]
        if missing:
            raise ConfigError(f"bundle safety block lacks {', '.join(missing)}; re-export the bundle "
                              "(gaitcast export) so it carries the joint limits")
        return cls(float(safety["min_angle_deg"]), float(safety["max_angle_deg"]),
                   float(safety["max_rate_deg_s"]))

    # ---- the device's configuration (protocol v1 SET_CONFIG units)
    def to_wire(self) -> tuple[int, int, int]:
        """(min, max) in 0.01 deg and the rate in 0.01 deg/s, as the device stores them."""
        self.check_device()
        return round(self.min_deg * CENTI), round(self.max_deg * CENTI), round(self.max_rate_deg_s * CENTI)

    @classmethod
    def from_wire(cls, min_cdeg: int, max_cdeg: int, rate_cdps: int) -> "Limits":
        return cls(min_cdeg / CENTI, max_cdeg / CENTI, rate_cdps / CENTI)

    def check_device(self, bounds: "Limits | None" = None) -> None:
        """Refuse limits the device would refuse (outside its hard bounds or the wire's range)."""
        b = bounds or DEVICE_BOUNDS
        if self.min_deg < b.min_deg or self.max_deg > b.max_deg:
            raise ConfigError(f"limits [{self.min_deg}, {self.max_deg}] deg lie outside the device's hard "
                              f"bounds [{b.min_deg}, {b.max_deg}] deg; choose limits inside them")
        if self.max_rate_deg_s > _WIRE_RATE_MAX_DEG_S:
            raise ConfigError(f"max_rate_deg_s {self.max_rate_deg_s} exceeds the protocol's maximum "
                              f"{_WIRE_RATE_MAX_DEG_S} deg/s (16-bit 0.01 deg/s field)")

    def agrees_with(self, other: "Limits", tol: float = 0.5 / CENTI) -> list[str]:
        """Names of the fields that differ by more than the wire's rounding."""
        return [n for n in ("min_deg", "max_deg", "max_rate_deg_s")
                if abs(getattr(self, n) - getattr(other, n)) > tol]


# How far outside the limits the joint may be at ENABLE: the device then starts its setpoint at the
# nearest limit (a step of at most this); farther out it refuses (firmware GC_ENABLE_MARGIN_CDEG).
ENABLE_MARGIN_DEG = 2.0

DEFAULT_LIMITS = Limits(min_deg=-5.0, max_deg=120.0, max_rate_deg_s=600.0)
DEVICE_BOUNDS = Limits(min_deg=-10.0, max_deg=150.0, max_rate_deg_s=_WIRE_RATE_MAX_DEG_S)
