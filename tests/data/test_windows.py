import numpy as np
import pytest

from gaitcast.data import WindowSpec, gait_labels, make_windows, window_starts, window_view
from gaitcast.errors import ConfigError



def test_window_starts_first_at_zero_every_stride_inside():
    spec = WindowSpec(1.0, 0.05, 0.05)
    s = window_starts(3000, 1000.0, spec)
    assert s[0] == 0 and np.all(np.diff(s) == 50)
    assert s[-1] + 1000 - 1 + 50 <= 2999 and s[-1] + 50 + 1000 - 1 + 50 > 2999


def test_window_label_alignment_to_the_sample(analytic):
    fs = 1000.0
    rec = analytic(n_cycles=5, period=1000, fs=fs)
    lab = gait_labels(rec)
    x = np.arange(rec.emg.shape[0], dtype=np.float32)[:, None].repeat(2, axis=1)  # value = sample index
    w = make_windows(x, lab, fs, WindowSpec(0.5, 0.05, 0.02))
    L, H = 500, 20
    xb = w.batch(slice(None))
    assert xb.shape == (len(w), 2, L)
    np.testing.assert_array_equal(xb[:, 0, 0], w.starts)
    np.testing.assert_array_equal(xb[:, 1, -1], w.starts + L - 1)
    j = w.starts + L - 1 + H
    np.testing.assert_array_equal(w.label_index, j)
    np.testing.assert_array_equal(w.pattern, lab.pattern[j])
    np.testing.assert_array_equal(w.phase_start, lab.phase[w.starts])
    np.testing.assert_array_equal(w.phase_end, lab.phase[w.starts + L - 1])
    assert np.all(lab.valid[w.starts]) and np.all(lab.valid[j])


def test_windows_are_views_not_copies():
    x = np.zeros((180 * 1200, 8), np.float32)
    v = window_view(x, 1200)
    assert v.shape == (180 * 1200 - 1199, 8, 1200)
    assert np.shares_memory(v, x)


def test_bad_spec():
    with pytest.raises(ConfigError):
        WindowSpec(window_s=0)
