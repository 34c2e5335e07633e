"""The zero position of a CAN (MIT mode) knee actuator, recorded in a small JSON file.

`gaitcast zero --link can:slcan:PORT --out zero.json` (leg straight, or at `--knee-angle`) reads the
motor's position in motor mode and records `offset_rad` = motor position - gear_ratio x knee angle
(docs/online.md, "The zero position"). `gaitcast run --zero zero.json` passes it to the link, so a
motor whose reported position moved while unpowered (a multiple of its rotor's turn at the output)
is re-zeroed by re-running `gaitcast zero`, and a session without it is caught by the first-angle
check (gaitcast.online.preflight).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from gaitcast.errors import ConfigError

_KEYS = ("offset_rad", "gear_ratio", "motor_id", "profile")


def record_zero(link, knee_angle_deg: float = 0.0) -> dict:
    """Enter motor mode (answered by the expected ID), read the position, exit (zero torque)."""
    link.check_motor()
    rep = link.last_check_reply
    offset = rep.p - link.map.gear_ratio * math.radians(knee_angle_deg)
    return {"offset_rad": round(offset, 6), "gear_ratio": link.map.gear_ratio,
            "motor_id": link.motor_id, "profile": link.profile, "knee_angle_deg": knee_angle_deg,
            "motor_position_rad": round(rep.p, 6)}


def write_zero(path, rec: dict) -> None:
    Path(path).write_text(json.dumps(rec, indent=2) + "\n")


def read_zero(path) -> dict:
    """The link options of a zero file (offset_rad, gear_ratio, motor_id, profile)."""
    try:
        rec = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the zero file {path}: {exc}; record one with "
                          "gaitcast zero --link can:... --out FILE") from None
    missing = [k for k in _KEYS if k not in rec]
    if missing:
        raise ConfigError(f"zero file {path} lacks {', '.join(missing)}: record it again with gaitcast zero")
    if not math.isfinite(float(rec["offset_rad"])):
        raise ConfigError(f"zero file {path}: offset_rad {rec['offset_rad']} is not finite")
    return {k: rec[k] for k in _KEYS}
