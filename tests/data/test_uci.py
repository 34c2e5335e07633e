import warnings

import numpy as np
import pytest

from gaitcast.data import gait_labels, load_dataset
from gaitcast.data.uci import read_uci_file
from gaitcast.errors import DataError

HEADER6 = ["File Name: marcha.log",
           "Channel 4: 'Recto Femoral', {n} values, engineering units: mV, no filters.",
           "Channel 5: 'Biceps Femoral', {n} values, engineering units: mV, no filters.",
           "Channel 6: 'Vasto Medial', {n} values, engineering units: mV, no filters.",
           "Channel 7: 'EMG Semitendinoso', {n} values, engineering units: mV, no filters.",
           "Channel 8: 'Flexo-Extensión', {n} values, engineering units: deg, no filters{ext}."]
DIGITAL = "Digitals combined (event=16, d=8, c=4, b=2, a=1): {n} values, ."


def _walk(n, fs=1000.0, sign=1.0, offset=0.0, pause=None):
    ph = (np.arange(n) / fs / 1.2) % 1
    a = 15 * np.sin(2 * np.pi * ph) ** 2 * (ph < 0.5) + 55 * np.exp(-((ph - 0.72) / 0.1) ** 2)
    if pause:
        a[pause[0]:pause[1]] = 0.0
    return sign * a + offset


def write_uci(path, n=12000, sign=1.0, offset=0.0, digital=False, overrun=0, extrap=False,
              garble=(), pause=None):
    rng = np.random.default_rng(0)
    emg = rng.normal(0, 0.02, (n, 4))
    fx = _walk(n + overrun, sign=sign, offset=offset, pause=pause)
    head = [h.format(n=n, ext=", extrapolated from 50 to 1000 samples per second" if extrap else "") for h in HEADER6]
    if digital:
        head.append(DIGITAL.format(n=n))
    rows = []
    for i in range(n + overrun):
        f = [f"{v:.4f}" for v in emg[i]] if i < n else ["", "", "", ""]
        f.append(f"{fx[i]:.1f}")
        if digital:
            f.append("31")
        rows.append("\t".join(f))
    for i in garble:
        rows[i] = rows[i].replace(rows[i].split("\t")[1], "x#1", 1)
    rows.append("\t" * (5 if digital else 4))
    path.write_bytes(("\r\n".join(head + [""] + rows) + "\r\n").encode("latin-1"))
    return path


def test_basic_shapes_rates_and_flexion_positive(tmp_path):
    r = read_uci_file(write_uci(tmp_path / "3Amar.txt", sign=-1.0, offset=12.0))
    assert r.emg.shape == (12000, 4) and r.emg_fs == r.angle_fs == 1000.0
    assert r.channels == ("RF", "BF", "VM", "ST") and (r.subject, r.trial) == ("3A", "mar")
    assert r.meta["goniometer_flipped"]
    assert np.percentile(r.angle, 99) > 45 and abs(np.percentile(r.angle, 5)) < 3
    assert gait_labels(r).n_cycles >= 8


def test_seven_header_lines_digital_column_and_overrun(tmp_path):
    r = read_uci_file(write_uci(tmp_path / "9Amar.txt", digital=True, overrun=7, extrap=True))
    assert r.emg.shape == (12000, 4) and r.angle.shape == (12000,)
    assert r.meta["goniometer_overrun_rows"] == 7 and r.meta["goniometer_declared_50hz"]
    assert r.meta["header_lines"] == 7 and r.meta["digital_column"]


def test_standing_value_near_zero_with_pause(tmp_path):
    r = read_uci_file(write_uci(tmp_path / "1Nmar.txt", offset=-20.0, pause=(4000, 6500)))
    assert abs(np.median(r.angle[4100:6400])) < 1.0
    assert "standing" in r.meta["goniometer_zero"]


def test_garbled_rows_dropped_counted_and_named(tmp_path):
    f = write_uci(tmp_path / "2Amar.txt", garble=(100, 5000))
    with pytest.warns(UserWarning, match=r"2Amar.txt: dropped 2 .*line 108"):
        r = read_uci_file(f)
    assert r.meta["bad_rows"] == 2 and r.emg.shape == (12000, 4) and np.isfinite(r.emg).all()


def test_more_than_one_percent_bad_rows_is_an_error(tmp_path):
    f = write_uci(tmp_path / "4Amar.txt", n=2000, garble=tuple(range(10, 40)))
    with pytest.raises(DataError, match=r"4Amar.txt: 30 of 2000 .* line 18"):
        read_uci_file(f)


def test_truncated_file(tmp_path):
    f = tmp_path / "5Amar.txt"
    f.write_bytes(b"File Name: x.log\r\nChannel 1: 'RF', 10 values\r\n")
    with pytest.raises(DataError, match="UCI"):
        read_uci_file(f)


def test_real_shared_files(shared_data):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the shared files are clean: no row may be dropped silently
        ds = load_dataset(shared_data / "uci-lower-limb")
    assert len(ds) == 11 and all(r.channels == ("RF", "BF", "VM", "ST") for r in ds)
    total = 0
    for r in ds:
        assert r.emg_fs == 1000.0 and r.emg.shape[0] == r.angle.size
        lo, hi = np.percentile(r.angle, [1, 99])
        assert 35 < hi < 80 and -8 < lo < 8, r.key  # flexion positive, standing near 0
        total += gait_labels(r).n_cycles
    assert 150 < total < 260  # README: ~330 s of walking, 6 to 40 strides per subject
    r10 = next(r for r in ds if r.subject == "10A")
    assert r10.meta["header_lines"] == 7 and r10.meta["digital_column"]


def test_unseen_header_line_is_kept_not_fatal(tmp_path):
    f = write_uci(tmp_path / "6Nmar.txt")
    text = f.read_bytes().decode("latin-1").replace("\r\n\r\n", "\r\nDate: 12/07/2012\r\n\r\n", 1)
    f.write_bytes(text.encode("latin-1"))
    r = read_uci_file(f)
    assert r.meta["extra_header_lines"] == ["Date: 12/07/2012"] and r.emg.shape == (12000, 4)
    assert (r.subject, r.trial) == ("6N", "mar")
