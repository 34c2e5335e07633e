"""One set of joint limits: the bundle's defaults, the host protocol's and the firmware's agree."""
import math

import pytest

from gaitcast.errors import ConfigError
from gaitcast.limits import DEFAULT_LIMITS, DEVICE_BOUNDS, Limits
from gaitcast.link import protocol as P


def _device_config() -> P.Config:
    from gaitcast_sim import _firmware
    dev = _firmware.UartDevice(0, 0.0)
    frames = P.FrameDecoder().feed(dev.receive(P.build_frame(P.GET_CONFIG), 1000))
    cmd, payload = frames[0]
    assert cmd == P.CONFIG, frames
    return P.Config.unpack(payload)


def test_firmware_defaults_are_the_host_defaults():
    assert _device_config().limits.agrees_with(DEFAULT_LIMITS) == []


def test_protocol_and_bundle_defaults_are_the_limits_defaults():
    from gaitcast.bundle.manifest import DEFAULT_SAFETY
    assert P.Config().limits == DEFAULT_LIMITS
    assert Limits.from_manifest(DEFAULT_SAFETY) == DEFAULT_LIMITS


def test_wire_round_trip_and_field_names_on_mismatch():
    assert Limits.from_wire(*DEFAULT_LIMITS.to_wire()) == DEFAULT_LIMITS
    other = Limits(DEFAULT_LIMITS.min_deg, 100.0, 300.0)
    assert DEFAULT_LIMITS.agrees_with(other) == ["max_deg", "max_rate_deg_s"]


@pytest.mark.parametrize("args, words", [
    ((10.0, 5.0, 100.0), "below max_deg"),
    ((0.0, math.nan, 100.0), "finite"),
    ((0.0, 90.0, 0.0), "> 0"),
])
def test_bad_limits_are_refused_with_the_field(args, words):
    with pytest.raises(ConfigError, match=words):
        Limits(*args)


def test_limits_the_device_would_refuse_are_refused_first():
    with pytest.raises(ConfigError, match="hard bounds"):
        Limits(-30.0, 120.0, 500.0).check_device()
    with pytest.raises(ConfigError, match="655.35"):
        Limits(0.0, 120.0, 800.0).to_wire()
    DEFAULT_LIMITS.check_device(DEVICE_BOUNDS)


def test_manifest_without_limits_names_the_fix():
    with pytest.raises(ConfigError, match="re-export"):
        Limits.from_manifest({"min_angle_deg": 0.0})
