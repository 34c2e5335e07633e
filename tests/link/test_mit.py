"""MIT mode codecs on the host against the shared vectors, and the motor range data."""
import json
import math
from pathlib import Path

import pytest

from gaitcast.errors import ConfigError
from gaitcast.link import mit

V = json.loads((Path(__file__).resolve().parents[1] / "vectors" / "mit.json").read_text())
R = mit.MotorRange(**V["range"])


def test_range_in_vectors_is_the_ak80_9_table():
    assert R == mit.MOTORS["AK80-9"]
    assert (R.p_min, R.p_max, R.v_max, R.t_max, R.kp_max, R.kd_max) == (-12.5, 12.5, 50, 18, 500, 5)


def test_scaling_vectors():
    for s in V["scaling"]:
        if "x" in s:
            assert mit.float_to_uint(s["x"], s["min"], s["max"], s["bits"]) == s["u"]
        else:
            assert mit.uint_to_float(s["u"], s["min"], s["max"], s["bits"]) == s["decoded"]


@pytest.mark.parametrize("bits", [12, 16])
@pytest.mark.parametrize("lo,hi", [(-12.5, 12.5), (-50, 50), (-18, 18), (0, 500), (0, 5)])
def test_both_ends_of_every_range(lo, hi, bits):
    top = (1 << bits) - 1
    assert mit.float_to_uint(lo, lo, hi, bits) == 0
    assert mit.float_to_uint(hi, lo, hi, bits) == top  # max does not overflow the field
    assert mit.float_to_uint(hi + 100, lo, hi, bits) == top
    assert mit.float_to_uint(float("nan"), lo, hi, bits) == 0
    assert mit.uint_to_float(top, lo, hi, bits) == hi
    assert mit.uint_to_float(0, lo, hi, bits) == lo
    step = (hi - lo) / top
    for x in (lo + step * 0.4, (lo + hi) / 3, hi - step * 0.3):
        assert abs(mit.uint_to_float(mit.float_to_uint(x, lo, hi, bits), lo, hi, bits) - x) <= step / 2 + 1e-12


@pytest.mark.parametrize("c", V["commands"], ids=lambda c: f"{c['profile']}-{c['p']}")
def test_command_vectors(c):
    data = mit.pack_command(c["profile"], R, c["p"], c["v"], c["kp"], c["kd"], c["t"])
    assert data.hex(" ").upper() == c["data"]
    assert list(mit.unpack_command(c["profile"], R, data)) == c["decoded"]


def test_profiles_differ_in_layout():
    a = mit.pack_command("legacy", R, 1.0, 2.0, 30.0, 1.0, 0.5)
    b = mit.pack_command("cubemars_v3", R, 1.0, 2.0, 30.0, 1.0, 0.5)
    assert a != b
    assert a[:2] == b[3:5]  # the 16-bit position moved behind Kp and Kd
    assert mit.cmd_id("legacy", 1) == (1, False)
    assert mit.cmd_id("cubemars_v3", 1) == (0x801, True)


@pytest.mark.parametrize("c", V["replies"], ids=lambda c: f"{c['profile']}-{c['p']}")
def test_reply_vectors(c):
    data = mit.pack_reply(c["profile"], R, c["motor_id"], c["p"], c["v"], c["t"],
                          c["temperature_c"], c["error"], c["long"])
    assert data.hex(" ").upper() == c["data"]
    rep = mit.unpack_reply(c["profile"], R, data)
    assert [rep.p, rep.v, rep.t] == pytest.approx(c["decoded"], abs=1e-12)


def test_bad_inputs_name_the_fix():
    with pytest.raises(ConfigError, match="choose one of"):
        mit.motor_range("AK99-1")
    with pytest.raises(ConfigError, match="needs p_min"):
        mit.motor_range("custom", t_min=-1, t_max=1)
    with pytest.raises(ConfigError, match="min < max"):
        mit.motor_range("AK80-9", t_min=5, t_max=5)
    with pytest.raises(ConfigError, match="profile"):
        mit.pack_command("mit2", R, 0, 0, 0, 0, 0)
    with pytest.raises(ValueError, match="6 or 8"):
        mit.unpack_reply("legacy", R, b"\x01\x02")
    with pytest.raises(ConfigError, match="non-zero"):
        mit.KneeMapping(0.0)


def test_knee_mapping_roundtrip():
    m = mit.KneeMapping(gear_ratio=-2.0, offset_rad=0.3)
    assert m.to_knee(m.to_motor(47.5)) == pytest.approx(47.5)
    assert m.to_motor(0.0) == 0.3
    assert m.vel_to_knee(m.vel_to_motor(100.0)) == pytest.approx(100.0)
    assert m.to_motor(90) == pytest.approx(-math.pi + 0.3)


def test_custom_range():
    r = mit.motor_range("custom", p_min=-4, p_max=4, v_min=-30, v_max=30, t_min=-9, t_max=9)
    assert mit.float_to_uint(4, r.p_min, r.p_max, 16) == 65535
