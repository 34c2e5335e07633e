"""Host side of the exoskeleton link: `open_link(spec)` gives a `Link` (docs/protocol.md).

Specs: ``uart:PORT[@BAUD]`` · ``can:slcan:PORT`` · ``can:socketcan:CHANNEL`` ·
``can:virtual[:CHANNEL]`` · ``none``. CAN options (keyword arguments): profile, motor, motor_id,
gear_ratio, offset_rad, kp, kd, plus python-can bus options.
"""
from __future__ import annotations

from gaitcast.errors import ConfigError
from gaitcast.link.base import Link, LinkError, LinkStats
from gaitcast.clock import wire_diff_us, wire_us
from gaitcast.link.protocol import Config, Nack, Status, Telemetry
from gaitcast.link.can import CanLink
from gaitcast.link.null import NullLink
from gaitcast.link.uart import UartLink

__all__ = ["open_link", "Link", "LinkError", "LinkStats", "Telemetry", "Status", "Config", "Nack",
           "wire_us"]

_USAGE = ("use uart:PORT[@BAUD], can:slcan:PORT, can:socketcan:CHANNEL, can:virtual[:CHANNEL] "
          "or none")


def open_link(spec: str, **options) -> Link:
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"link spec {spec!r} is empty: {_USAGE}")
    kind, _, rest = spec.partition(":")
    if kind == "none":
        if rest or options:
            raise ConfigError(f"link 'none' takes no port or options (got {spec!r} {options})")
        return NullLink()
    if kind == "uart":
        if not rest:
            raise ConfigError(f"link spec {spec!r} lacks the port: e.g. uart:/dev/ttyUSB0@921600")
        port, _, baud = rest.rpartition("@") if "@" in rest else (rest, "", "")
        try:
            baud_i = int(baud) if baud else 921600
        except ValueError:
            raise ConfigError(f"baud rate {baud!r} in {spec!r} is not a number: "
                              "e.g. uart:/dev/ttyUSB0@921600") from None
        return UartLink(port, baud_i, **options)
    if kind == "can":
        iface, _, channel = rest.partition(":")
        if iface not in ("slcan", "socketcan", "virtual"):
            raise ConfigError(f"CAN interface {iface!r} in {spec!r} is not supported: {_USAGE}")
        if iface in ("slcan", "socketcan") and not channel:
            raise ConfigError(f"link spec {spec!r} lacks the {'port' if iface == 'slcan' else 'channel'}:"
                              f" e.g. can:{iface}:{'/dev/ttyACM0' if iface == 'slcan' else 'can0'}")
        return CanLink(iface, channel or "gaitcast", **options)
    raise ConfigError(f"unknown link kind {kind!r} in {spec!r}: {_USAGE}")


def parse_link_options(items) -> dict:
    """KEY=VALUE strings (the CLI's --link-option) to open_link keyword arguments, numbers as numbers."""
    out = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep or not k:
            raise ConfigError(f"--link-option {it!r}: write KEY=VALUE, e.g. profile=cubemars_v3")
        try:
            out[k] = int(v)
        except ValueError:
            try:
                out[k] = float(v)
            except ValueError:
                out[k] = v
    return out
