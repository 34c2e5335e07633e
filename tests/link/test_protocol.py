"""Protocol v1 framing on the host: shared vectors, splits, and fuzzing of the decoder."""
import json
import random
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitcast.link import protocol as P

VECTORS = Path(__file__).resolve().parents[1] / "vectors"
UART = json.loads((VECTORS / "uart.json").read_text())


def unhex(s):
    return bytes.fromhex(s)


@pytest.mark.parametrize("v", UART["crc"], ids=lambda v: v["data"][:20] or "empty")
def test_crc_vectors(v):
    assert P.crc16_xmodem(unhex(v["data"])) == v["crc"]


def test_manual_example_frame_is_valid():
    frame = unhex("AA 01 45 18 61 BB")
    assert P.FrameDecoder().feed(frame) == [(0x45, b"")]
    assert P.build_frame(0x45) == frame


@pytest.mark.parametrize("v", UART["frames"], ids=lambda v: v["name"])
def test_build_vectors(v):
    assert P.build_frame(v["cmd"], unhex(v["payload"])) == unhex(v["frame"])


@pytest.mark.parametrize("v", UART["streams"], ids=lambda v: v["name"])
def test_stream_vectors_at_every_split(v):
    stream = unhex(v["stream"])
    want = [(c, unhex(p)) for c, p in v["frames"]]
    for split in range(len(stream) + 1):
        d = P.FrameDecoder()
        got = d.feed(stream[:split]) + d.feed(stream[split:])
        assert got == want, split
        assert (d.crc_errors, d.frame_errors) == (v["crc_errors"], v["frame_errors"])


def test_build_frame_rejects_bad_input():
    with pytest.raises(ValueError, match="63-byte"):
        P.build_frame(1, bytes(64))
    with pytest.raises(ValueError, match="not a byte"):
        P.build_frame(300)


def test_session_replies_parse():
    # Every device reply in the scripted session parses to the object the protocol describes.
    for step in UART["session"]:
        for cmd, payload in P.FrameDecoder().feed(unhex(step["tx"])):
            reply = P.parse_reply(cmd, payload)
            if step["name"] == "joint clamp":
                assert isinstance(reply, P.Telemetry)
                assert reply.faults & P.FAULT_JOINT_CLAMP and reply.faults & P.FAULT_RATE_CLAMP
            if step["name"].startswith("stale"):
                assert reply == P.Nack(P.SET_TARGET, P.NACK_STALE_SEQ)


def test_parse_reply_rejects_bad_length_and_unknown():
    with pytest.raises(ValueError, match="expected 12"):
        P.parse_reply(P.STATUS, b"\x00")
    with pytest.raises(ValueError, match="unknown device command"):
        P.parse_reply(0x42, b"")


def test_target_payload_roundtrip_and_saturation():
    seq, t, a, v, f = P.unpack_target(P.pack_target(70000, 2**33 + 5, 45.67, -1e9, 3))
    assert (seq, t, a, v, f) == (70000 & 0xFFFF, 5, 45.67, -327.68, 3)


def _occurs(frame: bytes, stream: bytes) -> bool:
    return frame in stream


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=400), st.integers(1, 50))
def test_fuzz_random_bytes_never_crash_or_invent_frames(data, chunk):
    d = P.FrameDecoder()
    got = []
    for i in range(0, len(data), chunk):
        got += d.feed(data[i:i + chunk])
    for cmd, payload in got:
        assert _occurs(P.build_frame(cmd, payload), data)  # present with its valid CRC and tail
    assert d.pending < P.MAX_LEN + P.OVERHEAD


def test_fuzz_mutated_frames():
    rng = random.Random(7)
    stream = bytearray()
    good = 0
    for _ in range(3000):
        f = bytearray(P.build_frame(rng.randrange(256), rng.randbytes(rng.randrange(12))))
        m = rng.randrange(3)
        if m == 1:
            f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
        elif m == 2:
            f = f[:rng.randrange(len(f))]
        else:
            good += 1
        stream += f
    d = P.FrameDecoder()
    got = []
    for i in range(0, len(stream), 37):
        got += d.feed(bytes(stream[i:i + 37]))
    for cmd, payload in got:
        assert _occurs(P.build_frame(cmd, payload), bytes(stream))
    assert len(got) > good * 0.8
    assert d.crc_errors > 0 and d.frame_errors > 0


def test_status_and_config_objects():
    s = P.Status.unpack(struct.pack(">BBHHHI", 2, 1, 5, 0, 0, 99))
    assert s.state_name == "SAFE"
    c = P.Config(200, -5.0, 100.0, 300.0)
    assert P.Config.unpack(c.pack()) == c
