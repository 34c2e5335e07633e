"""Other labs' CSV files as they come: header spellings and an explicit mapping (gaitcast.data.columns).

The headers below are written the way exports from other tools and public datasets name their
columns (a lab export from the issue, OpenSim's `knee_angle_r`, a Delsys Trigno-style
"R RECTUS FEMORIS: EMG 1 [V]", full muscle names and short forms), not in gaitcast's own convention."""
import numpy as np
import pytest

from gaitcast.data import load_dataset
from gaitcast.data.columns import classify, parse_mapping, resolve
from gaitcast.errors import DataError


def _write(folder, name, header, n=2400, fs=1200.0, comment=None):
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs
    cols = []
    for h in header:
        if h.lower().startswith(("time", "x[s]")) or h == "t":
            cols.append(t)
        elif "knee" in h.lower() or h == "KneeFlex":
            cols.append(30 + 30 * np.sin(2 * np.pi * t))
        else:
            cols.append(rng.standard_normal(n) * 1e-3)
    path = folder / name
    with open(path, "w") as f:
        if comment:
            f.write(comment + "\n")
        f.write(",".join(header) + "\n")
        for row in np.stack(cols, 1):
            f.write(",".join(f"{v:.9g}" for v in row) + "\n")
    return path


@pytest.mark.parametrize("name, want", [
    ("time_s", "time"), ("t", "time"), ("Time (s)", "time"), ("timestamp", "time"),
    ("knee_flex_deg", "knee"), ("knee_angle_deg", "knee"), ("KneeFlexion", "knee"), ("knee_angle_r", "knee"),
    ("R_Knee_Flex", "knee"), ("EMG_RF", "RF"), ("R_RF", "RF"), ("RF_EMG", "RF"), ("rf (mV)", "RF"),
    ("L_BF_emg", "BF"), ("right rectus femoris", "RF"), ("R RECTUS FEMORIS: EMG 1 [V]", "RF"),
    ("gastrocmed", "GM"), ("tibialisanterior", "TA"), ("Semitendinosus", "ST"),
    ("knee_moment", None), ("HAM", None), ("X[s]", None), ("Marker", None),
])
def test_spellings(name, want):
    assert classify(name) == want


def test_a_folder_of_another_labs_csv_loads_with_the_aliases(tmp_path):
    header = ["time_s", "RF", "VL", "ST", "BF", "TA", "knee_flex_deg"]
    for s in ("S07", "S08"):
        _write(tmp_path, f"{s}_walk1.csv", header)
    ds = load_dataset(tmp_path, subject_from=r"^(S\d+)", trial_from=r"_(walk\d+)")
    assert [(r.subject, r.trial) for r in ds] == [("S07", "walk1"), ("S08", "walk1")]
    r = ds.recordings[0]
    assert r.channels == ("RF", "VL", "ST", "BF", "TA") and r.emg_fs == pytest.approx(1200.0)
    assert np.nanmax(r.angle) > 55


def test_one_columns_option_maps_what_no_alias_knows(tmp_path):
    path = _write(tmp_path, "p3.csv", ["X[s]", "R RECTUS FEMORIS: EMG 1 [V]", "HAM", "GAS", "KneeFlex", "Marker"])
    with pytest.raises(DataError, match=r"\['X\[s\]', 'HAM', 'GAS', 'Marker'\] not recognised.*--columns"):
        load_dataset(path)
    ds = load_dataset(path, columns="time=X[s],BF=HAM,GM=GAS,knee=KneeFlex,skip=Marker")
    assert ds.recordings[0].channels == ("RF", "BF", "GM")


def test_both_sides_need_a_choice_and_the_mapping_makes_it(tmp_path):
    path = _write(tmp_path, "both.csv", ["time", "R_RF", "L_RF", "knee_angle_r", "knee_angle_l"])
    with pytest.raises(DataError, match="knee-angle column"):
        load_dataset(path)
    with pytest.raises(DataError, match=r"all map to RF.*--columns RF=R_RF,skip=L_RF"):
        load_dataset(path, columns="knee=knee_angle_r")
    ds = load_dataset(path, columns="knee=knee_angle_r,RF=R_RF")
    assert ds.recordings[0].channels == ("RF",)


def test_bad_mappings_name_the_fix(tmp_path):
    with pytest.raises(DataError, match="TARGET=SOURCE"):
        parse_mapping("knee")
    with pytest.raises(DataError, match="not time, knee, skip or a muscle"):
        parse_mapping("elbow=E1")
    with pytest.raises(DataError, match="not in the header"):
        resolve(["time", "RF", "knee"], parse_mapping("BF=HAM"))
    path = _write(tmp_path, "x.csv", ["time", "RF", "knee"])
    with pytest.raises(DataError, match="does not match the file name"):
        load_dataset(path, subject_from=r"S(\d+)")


def test_the_options_are_for_csv_only(shared_data):
    with pytest.raises(DataError, match="apply to CSV files"):
        load_dataset(shared_data / "uci-lower-limb", format="uci", columns="knee=K")


def test_every_dataset_command_takes_the_options(tmp_path, capsys):
    from gaitcast.cli import main
    _write(tmp_path, "P01_trial2.csv", ["t", "EMG_VL", "GAS", "KneeFlex"])
    assert main(["data", "info", str(tmp_path), "--columns", "GM=GAS,knee=KneeFlex",
                 "--subject-from", r"^(P\d+)", "--trial-from", r"trial(\d+)"]) == 0
    out = capsys.readouterr().out
    assert "P01" in out and "VL" in out and "GM" in out
