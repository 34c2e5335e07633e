import numpy as np
import pytest

from gaitcast.data import load_dataset
from gaitcast.data.csvfmt import write_csv
from gaitcast.data.loaders import detect_format
from gaitcast.errors import DataError


def test_csv_roundtrip_and_detection(small_synth, tmp_path):
    rec = small_synth[0]
    f = write_csv(rec, tmp_path / "S01_walk.csv")
    assert detect_format(f) == "csv" and detect_format(tmp_path) == "csv"
    back = load_dataset(f)[0]
    assert back.channels == rec.channels and back.emg_fs == rec.emg_fs and back.speed_kmh == 3.0
    np.testing.assert_allclose(back.emg, rec.emg, rtol=1e-5, atol=1e-7)
    assert (back.subject, back.trial) == (rec.subject, rec.trial)


def test_csv_errors(tmp_path):
    f = tmp_path / "a.csv"
    f.write_text("time,RF,XX,knee\n0,1,2,3\n0.001,1,2,3\n")
    with pytest.raises(DataError, match="XX"):
        load_dataset(f)
    f.write_text("RF,BF,knee\n0,1,2\n1,2,3\n")
    with pytest.raises(DataError, match="sampling rate"):
        load_dataset(f)
    f.write_text("# fs=1000\nRF,knee\n0.1,2\nabc,3\n")
    with pytest.raises(DataError, match=r"a.csv:4"):
        load_dataset(f)


def _write_c3d(path, n_frames=600, point_knee=True):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [1000]
    t = np.arange(n_frames) / 100
    knee = 30 + 30 * np.cos(2 * np.pi * t / 1.2)
    labels = ["EMG_RF", "R BF", "Force.Fz1"]
    analogs = np.random.default_rng(0).normal(0, 0.05, (1, 3, n_frames * 10))
    if point_knee:
        c["parameters"]["POINT"]["LABELS"]["value"] = ("LKneeAngles", "RKneeAngles")
        pts = np.zeros((4, 2, n_frames))
        pts[0, 1] = knee
        pts[0, 0] = -knee
        c["data"]["points"] = pts
    else:
        c["parameters"]["POINT"]["LABELS"]["value"] = ("M1",)
        c["data"]["points"] = np.zeros((4, 1, n_frames))
        labels.append("Knee_Flex")
        analogs = np.concatenate([analogs, np.repeat(knee, 10)[None, None]], axis=1)
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(labels)
    c["data"]["analogs"] = analogs
    c.write(str(path))
    return knee


def test_c3d_point_knee_by_name(tmp_path):
    pytest.importorskip("ezc3d")
    knee = _write_c3d(tmp_path / "P1_walk.c3d")
    ds = load_dataset(tmp_path / "P1_walk.c3d", side="R")
    r = ds[0]
    assert r.channels == ("RF", "BF") and r.emg_fs == 1000.0 and r.angle_fs == 100.0
    np.testing.assert_allclose(r.angle, knee, atol=1e-3)
    assert (r.subject, r.trial, r.meta["knee_channel"]) == ("P1", "walk", "RKneeAngles")


def test_c3d_analog_knee_and_errors(tmp_path):
    pytest.importorskip("ezc3d")
    knee = _write_c3d(tmp_path / "P2_walk.c3d", point_knee=False)
    r = load_dataset(tmp_path)[0]
    assert r.angle_fs == 1000.0 and r.meta["knee_channel"] == "Knee_Flex"
    np.testing.assert_allclose(r.angle[::10], knee, atol=1e-3)
    with pytest.raises(DataError, match="no analog channel"):
        load_dataset(tmp_path / "P2_walk.c3d", emg=["EMG_VL"])
    bad = tmp_path / "bad.c3d"
    bad.write_bytes((tmp_path / "P2_walk.c3d").read_bytes()[:300])
    with pytest.raises(DataError):
        load_dataset(bad)


def test_unknown_format_and_path(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "x.bin").write_bytes(b"\0\1")
    with pytest.raises(DataError, match="--format"):
        load_dataset(tmp_path / "x.bin")
    with pytest.raises(DataError, match="unknown format"):
        load_dataset(tmp_path, format="xls")
