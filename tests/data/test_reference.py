import numpy as np

from gaitcast.data.reference import build_reference, load_reference


def test_embedded_reference_matches_the_shared_measurements(shared_data):
    fresh = build_reference(shared_data / "reference-curves")
    stored = load_reference()
    np.testing.assert_allclose(fresh["knee_flexion_deg"]["mean"], stored["knee_flexion_deg"]["mean"], atol=1e-3)
    for m, curve in fresh["emg_envelope"]["curves"].items():
        np.testing.assert_allclose(curve, stored["emg_envelope"]["curves"][m], atol=1e-5)
    np.testing.assert_allclose(fresh["raw_emg"]["psd_norm"], stored["raw_emg"]["psd_norm"], atol=1e-7)


def test_reference_is_physiological():
    ref = load_reference()
    knee = np.asarray(ref["knee_flexion_deg"]["mean"])
    assert 55 < knee.max() < 75 and -5 < knee.min() < 15  # swing peak ~60-70 deg, extension near 0-10
    assert 60 < np.argmax(knee) < 85                       # swing peak around 70 % of the cycle
    f, p = np.asarray(ref["raw_emg"]["freq_hz"]), np.asarray(ref["raw_emg"]["psd_norm"])
    assert 30 < f[np.argmax(p)] < 150                      # sEMG spectrum peaks at tens of Hz
