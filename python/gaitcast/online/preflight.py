"""Checks before the actuator moves (docs/online.md, "Before the first ENABLE").

1. The bundle's limits reach the device. UART: SET_CONFIG in IDLE, GET_CONFIG read back, any field
   that differs refuses the session, named. CAN (MIT mode has no configuration frame): the link
   enforces the limits on the host, and the motor's position range, mapped to the knee through the
   gear ratio and offset, must cover them (else the motor would saturate inside the limits).
2. The motor answers (CAN: enter-motor-mode is answered by the expected ID, in MIT mode, within the
   link's timeout; `gaitcast.link.can` names what answered instead).
3. The first measured angle lies inside the joint limits. A joint outside them is refused: the
   device could only push it back in one step (the firmware refuses ENABLE there too, NACK 4),
   and a reading far outside (e.g. one gear turn off: the output was moved while unpowered) means
   the zero is wrong. Inside the limits, a first target far from the measured angle is ramped: both
   ends rate-limit it from the measured angle at max_rate (docs/protocol.md, §2 and §7).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from gaitcast.limits import ENABLE_MARGIN_DEG, Limits
from gaitcast.link import LinkError
from gaitcast.link import protocol as P
from gaitcast.online.errors import SinkError


class PreflightError(SinkError):
    """The device is not fit to be enabled; the message says what to check."""


@dataclass
class PreflightReport:
    limits: Limits
    device_limits: Limits | None = None   # what the device (or the CAN link) holds after the write
    motor_knee_range_deg: tuple[float, float] | None = None
    first_angle_deg: float | None = None

    def as_dict(self) -> dict:
        d = {"limits": self.limits.to_manifest()}
        if self.device_limits is not None:
            d["device_limits"] = self.device_limits.to_manifest()
        if self.motor_knee_range_deg is not None:
            d["motor_knee_range_deg"] = [round(x, 2) for x in self.motor_knee_range_deg]
        if self.first_angle_deg is not None:
            d["first_angle_deg"] = round(self.first_angle_deg, 2)
        return d


_FIELD_WIRE = {"min_deg": "min_angle", "max_deg": "max_angle", "max_rate_deg_s": "max_rate"}


def write_limits(link, limits: Limits, watchdog_ms: int = 150) -> Limits:
    """SET_CONFIG the limits in IDLE, read them back, refuse on any mismatch (naming the field)."""
    limits.check_device()
    # CAN: the state is the host's (no frame needed); UART: the device's STATUS.
    st = link._status() if hasattr(link, "check_motor") else link.get_status()
    if st.state == P.ACTIVE:
        link.disable()
    elif st.state in (P.SAFE, P.FAULT):
        link.clear_faults()
    link.set_config(P.Config.from_limits(limits, watchdog_ms))
    back = link.get_config()
    bad = limits.agrees_with(back.limits)
    if back.watchdog_ms != watchdog_ms:
        bad.append("watchdog_ms")
    if bad:
        got = {**back.limits.to_manifest(), "watchdog_ms": back.watchdog_ms}
        want = {**limits.to_manifest(), "watchdog_ms": watchdog_ms}
        names = ", ".join(f"{_FIELD_WIRE.get(n, n)} (device {got.get(_key(n))}, bundle {want.get(_key(n))})"
                          for n in bad)
        raise PreflightError(f"the device did not take the bundle's limits: {names} differ after "
                             "SET_CONFIG; check the device's firmware (its hard bounds) and do not "
                             "enable until GET_CONFIG reads back the bundle's limits")
    return back.limits


def _key(name: str) -> str:
    return {"min_deg": "min_angle_deg", "max_deg": "max_angle_deg",
            "max_rate_deg_s": "max_rate_deg_s"}.get(name, name)


def motor_knee_range(link) -> tuple[float, float]:
    """The knee angles the motor's MIT position field can express, through gear ratio and offset."""
    a, b = link.map.to_knee(link.range.p_min), link.map.to_knee(link.range.p_max)
    return (min(a, b), max(a, b))


def check_motor_range(link, limits: Limits) -> tuple[float, float]:
    lo, hi = motor_knee_range(link)
    if lo > limits.min_deg or hi < limits.max_deg:
        raise PreflightError(
            f"the motor's position range ({link.range.p_min:g}..{link.range.p_max:g} rad) maps to "
            f"knee {lo:.1f}..{hi:.1f} deg with gear ratio {link.map.gear_ratio:g} and offset "
            f"{link.map.offset_rad:g} rad, which does not cover the limits {limits.min_deg:g}.."
            f"{limits.max_deg:g} deg: check the motor model, gear_ratio and offset_rad (gaitcast zero)")
    return lo, hi


def check_first_angle(angle_deg: float, limits: Limits, tolerance_deg: float = ENABLE_MARGIN_DEG,
                      gear_ratio: float | None = None) -> None:
    """Refuse a first measured angle outside the limits; say when it looks like a lost zero."""
    if not math.isfinite(angle_deg):
        raise PreflightError(f"the first measured angle is {angle_deg}: the encoder reading is "
                             "broken; check the sensor and its cable")
    if limits.min_deg - tolerance_deg <= angle_deg <= limits.max_deg + tolerance_deg:
        return
    hint = ""
    if gear_ratio:
        turn = 360.0 / abs(gear_ratio)   # one turn of the motor's output, in knee degrees
        ks = [k for k in range(-20, 21) if k and limits.min_deg <= angle_deg - k * turn <= limits.max_deg]
        k = min(ks, key=abs) if ks else 0
        if k:
            hint = (f" It is {k:+d} turn(s) of the motor ({turn:g} deg of knee each) away from an "
                    "angle inside the limits: the output was probably moved while unpowered.")
    raise PreflightError(f"the joint's first measured angle {angle_deg:.1f} deg lies outside the limits "
                         f"{limits.min_deg:g}..{limits.max_deg:g} deg; nothing was enabled.{hint} "
                         "Check the zero position (gaitcast zero) and that the leg is inside the "
                         "orthosis's range, then start again")


def run_preflight(sink, limits: Limits, watchdog_ms: int = 150) -> PreflightReport:
    """All checks for a TargetSink before the session's first ENABLE. `none` passes trivially.
    UART: STATUS carries no angle, so the first-angle check is the firmware's (ENABLE outside the
    limits is refused with NACK 4, which the session reports and does not retry blindly)."""

    rep = PreflightReport(limits)
    if not sink.has_device:
        return rep
    link = sink.link
    try:
        if sink.is_can:
            rep.first_angle_deg = link.check_motor()   # enter motor mode: the expected ID answers
            rep.device_limits = write_limits(link, limits, watchdog_ms)   # the host enforces them
            rep.motor_knee_range_deg = check_motor_range(link, limits)
            check_first_angle(rep.first_angle_deg, limits, gear_ratio=link.range.gear_ratio
                              * link.map.gear_ratio)
        else:
            rep.device_limits = write_limits(link, limits, watchdog_ms)
    except LinkError as exc:
        raise PreflightError(f"the device failed the check before ENABLE: {exc}") from None
    return rep
