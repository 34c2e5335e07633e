"""Motor replies laid out byte by byte from the vendors' documentation, decoded by the host
(gaitcast.link.mit) and produced by the simulator's actuator (firmware/core/gc_mit.c).

Sources (the layouts below are transcribed from them field by field; no bytes were captured):
- CubeMars "AK Series Actuator Driver Manual" V1.0.8, §5.3 "MIT Power Mode Communication
  Protocol", table "MIT power mode driver board sending data definition": standard frame,
  DATA[0] driver board ID, DATA[1] position bits 15-8, DATA[2] position bits 7-0, DATA[3] speed
  bits 11-4, DATA[4] bits 7-4 speed bits 3-0 and bits 3-0 current bits 11-8, DATA[5] current
  bits 7-0, DATA[6] motor temperature, DATA[7] error code (the `legacy` profile).
- The same manual, §5.2.1 "Servo mode CAN upload message" (its example code): pos_int =
  DATA[0..1], spd_int = DATA[2..3], cur_int = DATA[4..5] (int16, big-endian); position =
  pos_int x 0.1 deg, speed = spd_int x 10 ERPM, current = cur_int x 0.01 A, temperature =
  DATA[6], error = DATA[7] (the `cubemars_v3` profile's reply, AK manual V3.0.1 §4.3 keeps it).
- Error codes as TMotorCANControl (neurobionics/TMotorCANControl, MIT_Params['ERROR_CODES'])
  lists them: 0 none, 1 over-temperature, 2 over-current, 3 over-voltage, 4 under-voltage,
  5 encoder fault, 6 phase current unbalance. AK80-9 MIT ranges: P +-12.5 rad, V +-50 rad/s,
  T +-18 N m (the same table).
- Temperature byte, legacy: the manual names DATA[6] "motor temperature" without a scale, and
  TMotorCANControl's parse_MIT_message reads it as plain degC, while gaitcast's legacy profile
  (docs/protocol.md §7) sends degC + 40 (mini-cheetah firmware). This is the per-firmware
  temperature scaling users hit (TMotorCANControl PR #4): the vectors pin gaitcast's choice,
  and `temperature_offset_c` (below) is what a board with the other firmware must change.
"""
import math

import pytest

from gaitcast.link import mit

AK80_9 = mit.motor_range("AK80-9")
LEGACY_TEMP_OFFSET_C = 40.0   # gaitcast's legacy profile; 0 on firmware that sends plain degC


def legacy_fields(d: bytes) -> dict:
    """The manual's §5.3 table, sliced independently of gaitcast's decoder."""
    return {"id": d[0], "p": d[1] << 8 | d[2], "v": d[3] << 4 | d[4] >> 4,
            "i": (d[4] & 0x0F) << 8 | d[5], "temp": d[6] if len(d) == 8 else None,
            "error": d[7] if len(d) == 8 else None}


def servo_fields(d: bytes) -> dict:
    """The manual's §5.2.1 upload message."""
    s16 = lambda k: int.from_bytes(d[k:k + 2], "big", signed=True)  # noqa: E731
    return {"pos_deg": s16(0) * 0.1, "erpm": s16(2) * 10.0, "amps": s16(4) * 0.01,
            "temp": d[6] - 256 if d[6] > 127 else d[6], "error": d[7]}


def span(u, lo, hi, bits):
    return u * (hi - lo) / ((1 << bits) - 1) + lo


LEGACY = [
    # motor 1, 1 rad, 0.5 rad/s, 2 N m, 30 degC, no error (docs/protocol.md §7's example)
    ("01 8A 3D 81 48 E3 46 00", 1, 1.0, 0.5, 2.0, 30.0, 0),
    # motor 3 at the range's ends: -12.5 rad, -50 rad/s, -18 N m, 85 degC, over-temperature
    ("03 00 00 00 00 00 7D 01", 3, -12.5, -50.0, -18.0, 85.0, 1),
    # motor 2, 0 rad, encoder fault (error 5)
    ("02 80 00 80 08 00 41 05", 2, 0.0, 0.0, 0.0, 25.0, 5),
]


@pytest.mark.parametrize("hexdata, mid, p, v, t, temp, err", LEGACY)
def test_legacy_reply_from_the_manuals_layout_is_decoded_by_the_host(hexdata, mid, p, v, t, temp, err):
    d = bytes.fromhex(hexdata)
    f = legacy_fields(d)
    assert f["id"] == mid and f["error"] == err
    assert f["temp"] - LEGACY_TEMP_OFFSET_C == temp
    # The manual's fields, scaled with the AK80-9 ranges, are the values of the vector ...
    assert span(f["p"], -12.5, 12.5, 16) == pytest.approx(p, abs=25 / 65535)
    assert span(f["v"], -50, 50, 12) == pytest.approx(v, abs=100 / 4095)
    assert span(f["i"], -18, 18, 12) == pytest.approx(t, abs=36 / 4095)
    # ... and the host's decoder reads the same.
    rep = mit.unpack_reply("legacy", AK80_9, d)
    assert (rep.motor_id, rep.error, rep.temperature_c) == (mid, err, temp)
    assert rep.p == pytest.approx(p, abs=25 / 65535)
    assert rep.v == pytest.approx(v, abs=100 / 4095)
    assert rep.t == pytest.approx(t, abs=36 / 4095)


def test_legacy_six_byte_reply_of_the_manuals_dlc():
    rep = mit.unpack_reply("legacy", AK80_9, bytes.fromhex("01 8A 3D 81 48 E3"))
    assert rep.temperature_c is None and rep.error == 0 and rep.p == pytest.approx(1.0, abs=1e-3)


SERVO = [
    # 57.2 deg, 0 ERPM, 5 A, 30 degC, no error
    ("02 3C 00 00 01 F4 1E 00", 57.2, 0.0, 5.0, 30, 0),
    # -57.2 deg, -1000 ERPM, -5 A, 25 degC, encoder fault
    ("FD C4 FF 9C FE 0C 19 05", -57.2, -1000.0, -5.0, 25, 5),
    # a cold motor: -5 degC is a signed byte
    ("00 00 00 00 00 00 FB 00", 0.0, 0.0, 0.0, -5, 0),
]


@pytest.mark.parametrize("hexdata, pos_deg, erpm, amps, temp, err", SERVO)
def test_cubemars_upload_message_from_the_manuals_layout_is_decoded_by_the_host(
        hexdata, pos_deg, erpm, amps, temp, err):
    d = bytes.fromhex(hexdata)
    f = servo_fields(d)
    assert f["pos_deg"] == pytest.approx(pos_deg) and f["erpm"] == pytest.approx(erpm)
    assert f["amps"] == pytest.approx(amps) and (f["temp"], f["error"]) == (temp, err)
    rep = mit.unpack_reply("cubemars_v3", AK80_9, d)
    assert math.degrees(rep.p) == pytest.approx(pos_deg, abs=1e-9)
    # speed: ERPM / pole pairs = rotor RPM, / internal gear = output RPM
    assert rep.v == pytest.approx(erpm * 2 * math.pi / 60 / (AK80_9.pole_pairs * AK80_9.gear_ratio))
    assert rep.t == pytest.approx(amps * AK80_9.kt_nm_per_a)
    assert (rep.temperature_c, rep.error) == (temp, err)


@pytest.mark.parametrize("profile", ["legacy", "cubemars_v3"])
def test_the_simulators_actuator_produces_the_manuals_layout(profile):
    from dataclasses import asdict

    from gaitcast_sim import _firmware

    knee_deg, temp = 57.2, 30.0
    a = _firmware.MitActuator(profile, asdict(AK80_9), 4, 100000, 1.0, 0.0, True, 0, knee_deg)
    a.temperature_c = temp
    exit_frame = mit.EXIT      # zero torque, the joint at rest: answered with the motor's state
    d = bytes(a.receive(a.command_id, exit_frame, 1000))
    assert len(d) == 8
    if profile == "legacy":
        f = legacy_fields(d)
        assert f["id"] == 4 and f["error"] == 0
        assert f["temp"] == temp + LEGACY_TEMP_OFFSET_C
        assert span(f["p"], -12.5, 12.5, 16) == pytest.approx(math.radians(knee_deg), abs=25 / 65535)
        assert f["v"] in (2047, 2048) and f["i"] in (2047, 2048)   # 0 rad/s, 0 N m: mid-span
    else:
        f = servo_fields(d)
        assert f["pos_deg"] == pytest.approx(knee_deg, abs=0.05)
        assert f["erpm"] == 0 and f["amps"] == 0 and (f["temp"], f["error"]) == (30, 0)
    # Hot: error 1 (over-temperature) in the error byte, as the manual's error code table has it.
    a.temperature_c = 90.0
    assert bytes(a.receive(a.command_id, exit_frame, 2000))[7] == 1
