"""The C firmware core through the simulator's binding: the shared scripted session and rules."""
import json
from pathlib import Path

from gaitcast_sim import _firmware
from gaitcast.limits import DEFAULT_LIMITS
from gaitcast.link import protocol as P

UART = json.loads((Path(__file__).resolve().parents[1] / "vectors" / "uart.json").read_text())


def test_scripted_session_matches_vectors():
    dev = _firmware.UartDevice(0, 0.0)  # the vectors assume a joint at 0 deg
    for step in UART["session"]:
        assert dev.receive(bytes.fromhex(step["rx"]), step["now_us"]).hex(" ").upper() == step["tx"], step["name"]


def test_watchdog_trips_after_watchdog_ms_and_recovery_rule():
    t = 1_000_000
    dev = _firmware.UartDevice(t, 40.0)
    dev.receive(P.build_frame(P.ENABLE), t)
    dev.receive(P.build_frame(P.SET_TARGET, P.pack_target(1, 0, 40.0, 0, 0)), t)
    trip = None
    for ms in range(1, 400):
        dev.advance(t + ms * 1000)
        if dev.state == P.SAFE:
            trip = ms
            break
    assert trip is not None and 150 < trip <= 151
    assert dev.faults & P.FAULT_WATCHDOG
    now = t + 400_000
    dev.advance(now)  # time runs forward for the controller before the next bytes arrive
    assert P.FrameDecoder().feed(dev.receive(P.build_frame(P.ENABLE), now))[0][0] == P.NACK
    dev.receive(P.build_frame(P.CLEAR_FAULTS), now)
    assert dev.state == P.IDLE
    dev.receive(P.build_frame(P.ENABLE), now)
    measured = dev.angle_deg
    dev.receive(P.build_frame(P.SET_TARGET, P.pack_target(9, 0, 110.0, 0, 0)), now)
    dev.advance(now + 20_000)  # 20 ms at the default rate limit
    step = DEFAULT_LIMITS.max_rate_deg_s * 0.020
    assert abs(dev.setpoint_deg - (measured + step)) < 1.1


def test_knee_parameters_are_checked():
    import pytest
    with pytest.raises(ValueError, match="unknown knee parameter 'mass'"):
        _firmware.UartDevice(0, 10.0, {"mass": 3})
    with pytest.raises(ValueError, match="min_angle < max_angle"):
        _firmware.UartDevice(0, 10.0, {"min_angle_deg": 50, "max_angle_deg": 10})


def test_fuzz_c_decoder_through_the_binding():
    """Random and mutated bytes into the C firmware never crash it, and every reply it sends is a
    well-formed frame of the right length."""
    import random

    rng = random.Random(11)
    dev = _firmware.UartDevice(0, 0.0)
    dec = P.FrameDecoder()
    t = 0
    for _ in range(3000):
        kind = rng.randrange(3)
        if kind == 0:
            chunk = rng.randbytes(rng.randrange(1, 40))
        else:
            f = bytearray(P.build_frame(rng.choice([1, 2, 3, 4, 5, 0x10, 0x20, 0x21, 0x77]),
                                        rng.randbytes(rng.choice([0, 4, 8, 11, 3]))))
            if kind == 2:
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
            chunk = bytes(f)
        t += 700
        dev.advance(t)
        out = dev.receive(chunk, t)
        frames = dec.feed(out)
        assert dec.pending == 0 and dec.crc_errors == 0 and dec.frame_errors == 0
        for cmd, payload in frames:
            P.parse_reply(cmd, payload)  # well-formed, right length
    c = dev.counters
    assert c["rx_ok"] > 900 and c["rx_crc_errors"] > 0 and c["rx_frame_errors"] > 0
    assert c["tx_overflows"] == 0
