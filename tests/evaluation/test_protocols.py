"""Split logic of the protocols: who trains, who calibrates, who is tested, and the gaps between."""
import numpy as np
import pytest

from gaitcast.data import WindowSpec, angle_on_emg_timeline
from gaitcast.errors import ConfigError, DataError
from gaitcast.evaluation import protocols

SPEC = WindowSpec(1.0, 0.05, 0.05)


def keys(recs):
    return sorted(r.key for r in recs)


def test_loso_k_trials_per_speed(multi_trial):
    ds, _ = multi_trial
    for k in (0, 1, 2):
        splits = protocols.loso(ds, k, spec=SPEC)
        assert [s.fold for s in splits] == ds.subjects()
        for s in splits:
            assert all(r.subject != s.target for r in s.train)
            assert len(s.train) == 2 * 2 * 3  # the other two subjects, every trial
            assert all(r.subject == s.target for r in s.calib + s.test)
            assert len(s.calib) == 2 * k and len(s.test) == 2 * (3 - k)
            for speed in (3.0, 4.0):  # the first k trials of each speed calibrate
                trials = sorted((r for r in ds if r.subject == s.target and r.speed_kmh == speed),
                                key=lambda r: r.trial)
                assert keys([r for r in s.calib if r.speed_kmh == speed]) == keys(trials[:k])
            assert not set(keys(s.calib)) & set(keys(s.test))
    with pytest.raises(ConfigError, match="would leave none to test"):
        protocols.loso(ds, 3, spec=SPEC)


def test_loso_needs_two_subjects_and_known_targets(multi_trial):
    ds, _ = multi_trial
    with pytest.raises(DataError, match="at least 2 subjects"):
        protocols.loso(ds.select(subjects=["S01"]), 1)
    with pytest.raises(ConfigError, match="unknown subject"):
        protocols.loso(ds, 1, targets=["S09"])


def test_one_recording_calibration_gap_and_fixed_test_part(one_recording):
    ds, _ = one_recording
    rec = ds[0]
    n, L, H = rec.emg.shape[0], 1000, 50
    c_end = round(0.3 * n)
    tests = []
    for k in range(4):
        calib, test = protocols.one_recording_split(rec, k, 0.3, SPEC)
        assert len(calib) == (k > 0)
        if k:
            key, a, b = protocols.source_range(calib[0])
            assert (key, a, b) == (rec.key, 0, (c_end // 3) * k)
        key, a, b = protocols.source_range(test)
        assert (key, b) == (rec.key, n) and a == c_end + L + H  # gap: one window + the horizon
        tests.append(test)
        # the test part is the original samples, not a copy that drifted
        np.testing.assert_array_equal(test.emg, rec.emg[a:])
    for t in tests[1:]:  # every k tests the same stretch
        np.testing.assert_array_equal(t.emg, tests[0].emg)
    with pytest.raises(ConfigError, match="shorter than one window"):
        protocols.one_recording_split(rec, 1, 0.3, SPEC, gap_s=0.5)
    with pytest.raises(ConfigError, match="calib_fraction"):
        protocols.one_recording_split(rec, 1, 1.2, SPEC)
    with pytest.raises(ConfigError, match="0..3"):
        protocols.one_recording_split(rec, 4, 0.3, SPEC)


def test_loso_on_one_recording_dataset_uses_the_calibration_part(one_recording):
    ds, _ = one_recording
    splits = protocols.loso(ds, 2, spec=SPEC)
    for s in splits:
        assert [r.subject for r in s.train] == [x for x in ds.subjects() if x != s.target]
        assert s.notes["mode"] == "one-recording" and len(s.calib) == 1 and len(s.test) == 1


def test_slice_keeps_angle_aligned_with_emg(multi_trial):
    ds, _ = multi_trial
    rec = ds[0]  # EMG 1000 Hz, angle 100 Hz: a cut at sample 1234 is between angle samples
    part = protocols.slice_recording(rec, 1234, 9000, "x")
    full = angle_on_emg_timeline(rec)[1234:9000]
    got = angle_on_emg_timeline(part)
    ok = np.isfinite(got) & np.isfinite(full)
    assert ok.sum() > 7000
    np.testing.assert_allclose(got[ok], full[ok], atol=1e-6)


def test_trials_protocol_holds_out_one_trial_of_every_speed(multi_trial):
    ds, _ = multi_trial
    splits = protocols.trials(ds, targets=["S02"], spec=SPEC)
    assert [s.fold for s in splits] == ["S02/f0", "S02/f1", "S02/f2"]
    held = []
    for s in splits:
        assert sorted(r.speed_kmh for r in s.test) == [3.0, 4.0]
        assert all(r.subject == "S02" for r in s.train + s.test) and not s.calib
        assert not set(keys(s.train)) & set(keys(s.test)) and len(s.train) == 4
        held += keys(s.test)
    assert sorted(held) == keys([r for r in ds if r.subject == "S02"])  # each trial tested once
    with pytest.raises(ConfigError, match="--folds 3 or fewer"):
        protocols.trials(ds, targets=["S02"], folds=4)


def test_trials_protocol_on_one_recording_is_blocked_and_purged(one_recording):
    ds, _ = one_recording
    splits = protocols.trials(ds, targets=["S01"], folds=4, spec=SPEC)
    n = ds[0].emg.shape[0]
    tested = []
    for s in splits:
        _, a, b = protocols.source_range(s.test[0])
        tested.append((a, b))
        for r in s.train:
            _, c, d = protocols.source_range(r)
            assert d <= a - 1050 or c >= b + 1050  # purged by window + horizon on both sides
    assert tested[0][0] == 0 and tested[-1][1] == n


def test_check_disjoint_catches_overlap(one_recording):
    ds, _ = one_recording
    rec = ds[0]
    bad = protocols.Split("x", rec.subject, 1, [], [protocols.slice_recording(rec, 0, 10000, "c")],
                          [protocols.slice_recording(rec, 10500, 20000, "t")])
    protocols.check_disjoint(bad, min_gap=0)  # no shared sample ...
    with pytest.raises(DataError, match="within 1000 samples"):
        protocols.check_disjoint(bad, min_gap=1000)  # ... but a test window would reach back into calib


def test_unknown_protocol():
    with pytest.raises(ConfigError, match="unknown protocol"):
        protocols.make_splits(None, "kfold")
