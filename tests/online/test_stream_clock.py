"""The stale rule's anchor: by sample count, a gap makes fresh samples look late; by capture time
(LSL stamps), fresh samples after a gap are on time and a released backlog is still old."""
from gaitcast.online.stream_clock import StreamAnchor

FS, BLOCK = 500.0, 5          # 10 ms blocks


def _feed(anchor, blocks, capture):
    """Each block arrives 1 ms after its last sample's capture (µs)."""
    out = []
    for end_index, t_cap in blocks:
        out.append(anchor.data_time(end_index, t_cap + 1000, t_cap if capture else None) - (t_cap + 1000))
    return out                # due minus arrival: 0 on time, negative when late


def _stream(n_blocks, first_index, t_first_us):
    return [(first_index + (k + 1) * BLOCK, t_first_us + (k + 1) * 10_000) for k in range(n_blocks)]


def test_after_a_gap_a_count_calls_fresh_samples_late_and_capture_stamps_do_not():
    t0 = 5_000_000
    before = _stream(200, 0, t0)                                    # 2 s of stream
    after = _stream(100, 200 * BLOCK, t0 + 2_000_000 + 1_000_000)   # the next samples, 1 s later
    by_count = _feed(StreamAnchor(FS, 1.0), before + after, capture=False)
    by_capture = _feed(StreamAnchor(FS, 1.0), before + after, capture=True)
    assert all(abs(d) < 1 for d in by_count[:200]) and all(abs(d) < 1 for d in by_capture[:200])
    assert all(d < -990_000 for d in by_count[200:])     # 1 s late, for the anchor's window
    assert all(abs(d) < 1 for d in by_capture[200:])     # on time at once


def test_a_backlog_stamped_at_capture_is_still_old():
    t0 = 5_000_000
    a = StreamAnchor(FS, 1.0)
    for end_index, t_cap in _stream(200, 0, t0):
        a.data_time(end_index, t_cap + 1000, t_cap)
    # 300 ms of samples captured on schedule but delivered together when a stall ends.
    t_release = t0 + 2_000_000 + 300_000 + 1000
    late = [a.data_time(e, t_release, t) - t_release for e, t in _stream(30, 200 * BLOCK, t0 + 2_000_000)]
    assert late[0] <= -290_000 and late[-1] > -1000 and late == sorted(late)
