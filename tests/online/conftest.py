import numpy as np
import pytest

from gaitcast.online import lsl_env

# liblsl reads its configuration when pylsl is imported: point it at the loopback-only file before
# any test in this folder can import pylsl.
lsl_env.configure()


def make_recording(seconds=3.0, fs=1000.0, channels=("RF", "VL", "BF", "ST"), seed=0, key=("S01", "T1")):
    from gaitcast.data.recording import Recording

    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    emg = (rng.standard_normal((n, len(channels))) * 1e-4).astype(np.float32)
    # A sample counter in channel 0 lets tests check order and completeness exactly.
    emg[:, 0] = np.arange(n, dtype=np.float32)
    t = np.arange(int(seconds * 100)) / 100.0
    angle = 30 + 25 * np.sin(2 * np.pi * t)
    return Recording(emg, fs, angle, 100.0, channels, key[0], key[1], 3.0, {"emg_units": "V"})


@pytest.fixture
def recording():
    return make_recording()
