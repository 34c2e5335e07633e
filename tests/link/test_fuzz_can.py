"""Fuzzing the CAN-side decoders: the SLCAN adapter's line parser and the MIT reply decoder."""
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from gaitcast_sim.slcan import SlcanAdapter
from gaitcast.link import mit


class _FakePty:
    def __init__(self):
        self.out = bytearray()

    def write(self, data):
        self.out += data


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=40) | st.sampled_from([b"O\r", b"C\r", b"t00180011223344556677\r",
                                                           b"T0000080181122\r", b"\r", b"S8\r"]),
                max_size=30))
def test_slcan_adapter_never_crashes_and_only_delivers_well_formed_frames(chunks):
    frames = []
    pty = _FakePty()
    a = SlcanAdapter(pty, lambda arb, ext, data, t: frames.append((arb, ext, data)))
    for c in chunks:
        a.feed(c, 0)
    for arb, ext, data in frames:
        assert len(data) <= 8 and 0 <= arb < (1 << 29 if ext else 1 << 12)
    assert set(pty.out) <= set(b"\r\azZVNFv0123456789ABCDEFGC")


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(mit.PROFILES), st.binary(min_size=0, max_size=8))
def test_mit_reply_decoder_is_total(profile, data):
    r = mit.MOTORS["AK80-9"]
    try:
        rep = mit.unpack_reply(profile, r, data)
    except ValueError:
        assert len(data) not in ((8,) if profile == "cubemars_v3" else (6, 8))
        return
    assert all(math.isfinite(x) for x in (rep.p, rep.v, rep.t))
    if profile == "legacy":
        assert r.p_min <= rep.p <= r.p_max and r.t_min <= rep.t <= r.t_max
