"""Replay source: complete, in order, paced on absolute deadlines, faults as specified."""
import math

import numpy as np
import pytest

from conftest import make_recording
from gaitcast.online.errors import SourceError
from gaitcast.online.sources import ReplayFaults, ReplaySource, check_against_bundle, parse_source_spec


def _all(src, timeout=2.0):
    out = []
    while True:
        b = src.read(timeout_s=timeout)
        if b is None:
            if src.finished:
                return out
            continue
        out.append(b)


def test_fast_replay_delivers_every_sample_in_order():
    rec = make_recording(seconds=2.0, fs=1000.0)
    blocks = _all(ReplaySource(rec, speed=math.inf, block_ms=7))
    x = np.concatenate([b.samples for b in blocks])
    np.testing.assert_array_equal(x, rec.emg)
    assert all(b.samples.shape[0] == 7 for b in blocks[:-1])
    assert [b.start_index for b in blocks] == [7 * i for i in range(len(blocks))]


def test_paced_replay_follows_absolute_deadlines():
    # 0.6 s of data at 4x: each block must arrive at or after its deadline, never drift late.
    rec = make_recording(seconds=0.6, fs=1000.0)
    src = ReplaySource(rec, speed=4.0, block_ms=10)
    blocks = _all(src)
    t0 = src._t0_us
    due = np.array([t0 + b.end_index / 1000.0 / 4.0 * 1e6 for b in blocks])
    got = np.array([b.t_arrival_us for b in blocks], dtype=float)
    assert np.all(got >= due - 1)
    # Arrival order follows the deadlines; the span covers the whole replay (not faster).
    assert got[-1] - t0 >= 0.15e6 - 1


def test_stall_holds_blocks_back_then_releases_the_backlog():
    rec = make_recording(seconds=1.0, fs=1000.0)
    src = ReplaySource(rec, speed=4.0, block_ms=10, faults=ReplayFaults(stall_at_s=0.3, stall_s=0.4))
    blocks = _all(src)
    t0 = src._t0_us
    late = [b for b in blocks if 0.3 <= b.end_index / 1000 < 0.7]
    assert late and all(b.t_arrival_us - t0 >= 0.7 / 4 * 1e6 - 1 for b in late)
    np.testing.assert_array_equal(np.concatenate([b.samples for b in blocks]), rec.emg)


def test_nan_burst_lands_on_channel_zero_in_the_given_span():
    rec = make_recording(seconds=1.0, fs=1000.0)
    blocks = _all(ReplaySource(rec, speed=math.inf, faults=ReplayFaults(nan_at_s=0.25, nan_s=0.05)))
    x = np.concatenate([b.samples for b in blocks])
    bad = np.flatnonzero(np.isnan(x).any(axis=1))
    assert bad[0] == 250 and bad[-1] == 299 and bad.size == 50
    assert not np.isnan(x[:, 1:]).any()


def test_timeout_returns_none_without_finishing():
    rec = make_recording(seconds=1.0, fs=1000.0)
    src = ReplaySource(rec, speed=0.01, block_ms=10)   # first block due after 1 s
    assert src.read(timeout_s=0.02) is None and not src.finished


def test_bundle_mismatch_is_refused_with_the_reason():
    src = ReplaySource(make_recording(), speed=math.inf)
    with pytest.raises(SourceError, match="do not match the bundle"):
        check_against_bundle(src, ("RF", "VL", "ST", "BF"), 1000.0)
    with pytest.raises(SourceError, match="sampling rate"):
        check_against_bundle(src, src.channels, 2000.0)


@pytest.mark.parametrize("spec,msg", [
    ("file.npz", "expected replay:PATH"),
    ("replay:", "expected replay:PATH"),
    ("replay:x?speedy=2", "unknown option"),
    ("lsl:NAME?speed=2", "unknown option"),
])
def test_bad_specs(spec, msg):
    with pytest.raises(SourceError, match=msg):
        parse_source_spec(spec)


def test_spec_options_parse():
    kind, target, o = parse_source_spec("replay:/d/ds?recording=S01/T1&speed=max&stall=5:1")
    assert (kind, target, o) == ("replay", "/d/ds", {"recording": "S01/T1", "speed": "max", "stall": "5:1"})
