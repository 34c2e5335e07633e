import json

import numpy as np
import pytest

from gaitcast.data import Dataset, Recording, load_dataset, save_dataset
from gaitcast.errors import DataError


def _rec(subject="S1", trial="t1", channels=("RF", "BF")):
    rng = np.random.default_rng(0)
    return Recording(rng.normal(size=(500, len(channels))).astype(np.float32), 1000.0,
                     rng.normal(size=30), 60.0, channels, subject, trial, 3.0, {"k": 1})


def test_roundtrip(tmp_path):
    ds = Dataset([_rec(), _rec(trial="t2")], {"meta": {"x": 1}})
    save_dataset(ds, tmp_path)
    back = load_dataset(tmp_path)
    assert len(back) == 2 and back.subjects() == ["S1"]
    for a, b in zip(ds, back):
        np.testing.assert_array_equal(a.emg, b.emg)
        np.testing.assert_array_equal(a.angle, b.angle)
        assert (a.channels, a.emg_fs, a.angle_fs, a.speed_kmh, a.meta) == (b.channels, b.emg_fs, b.angle_fs, b.speed_kmh, b.meta)


def test_truncated_file_is_an_error(tmp_path):
    save_dataset(Dataset([_rec()]), tmp_path)
    f = next(tmp_path.glob("*.npz"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(DataError, match="truncated or corrupt"):
        load_dataset(tmp_path)


def test_channels_not_matching_manifest(tmp_path):
    save_dataset(Dataset([_rec()]), tmp_path)
    m = json.loads((tmp_path / "manifest.json").read_text())
    m["recordings"][0]["channels"] = ["RF", "BF", "VM"]
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(DataError, match="manifest"):
        load_dataset(tmp_path)


def test_unknown_muscle_and_mismatch():
    with pytest.raises(DataError, match="unknown muscle"):
        _rec(channels=("RF", "XYZ"))
    with pytest.raises(DataError, match="columns"):
        Recording(np.zeros((10, 3), np.float32), 1000.0, np.zeros(10), 1000.0, ("RF", "BF"), "s", "t")


def test_select_unknown_subject():
    ds = Dataset([_rec()])
    with pytest.raises(DataError, match="no subject"):
        ds.select(subjects=["S9"])


def test_regenerating_a_folder_removes_the_old_generations_files_only(tmp_path):
    save_dataset(Dataset([_rec(trial="v2.5_t1"), _rec(trial="v3_t1")]), tmp_path)
    (tmp_path / "notes.txt").write_text("mine")
    save_dataset(Dataset([_rec(trial="v3_t1"), _rec(trial="v4_t1")]), tmp_path)
    names = sorted(p.name for p in tmp_path.glob("*.npz"))
    assert names == ["S1__v3_t1.npz", "S1__v4_t1.npz"]
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert [r.trial for r in load_dataset(tmp_path)] == ["v3_t1", "v4_t1"]


def test_unlisted_recording_files_are_named_in_a_warning(tmp_path):
    save_dataset(Dataset([_rec()]), tmp_path)
    np.savez_compressed(tmp_path / "S9__stray.npz", emg=np.zeros((10, 2)), angle=np.zeros(3))
    with pytest.warns(UserWarning, match=r"1 \.npz file\(s\) not listed in manifest.json are ignored \(S9__stray.npz\)"):
        ds = load_dataset(tmp_path)
    assert len(ds) == 1
