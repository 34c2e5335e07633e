import numpy as np
import pytest

from gaitcast.data import Recording


@pytest.fixture(scope="session")
def small_synth():
    """The small fast default dataset used across the data tests."""
    from gaitcast.data.synth import generate

    return generate(subjects=3, speeds=(3.0,), trials=2, duration_s=20, seed=0)


def analytic_recording(n_cycles=8, period=1200, fs=1200.0, mu=30.0, sigma=25.0, channels=("RF", "BF")):
    """angle = sigma + mu*cos(2 pi (i - period/2) / period): flexion peaks exactly at
    period/2 + k*period (k = 0..n_cycles), so n_cycles complete cycles lie inside the recording."""
    n = (n_cycles + 1) * period
    i = np.arange(n)
    angle = sigma + mu * np.cos(2 * np.pi * (i - period // 2) / period)
    rng = np.random.default_rng(0)
    emg = rng.normal(0, 0.01, (n, len(channels))).astype(np.float32)
    return Recording(emg, fs, angle, fs, channels, "A1", "t1", 3.0, {})


@pytest.fixture
def analytic():
    return analytic_recording
