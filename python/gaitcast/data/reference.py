"""Measured reference curves behind the synthetic generator, embedded as `reference_curves.json`.

The generator must run on a machine without the shared data folder, so the few numbers it needs are
derived once from the public measurements in ../shared/data/reference-curves/ and stored in the
package (per-cycle means: 100 points per curve, plus one spectrum). `build_reference(folder)`
recomputes them; tests check the stored file against a rebuild when the folder is present:

    python -m gaitcast.data.reference ../shared/data/reference-curves   # rewrites the JSON

Sources (see docs/synthetic-data.md):
- falisse-3dpredictsim/ExperimentalData.mat (MIT): knee angle (mean and std over 11 trials) and EMG
  envelopes of the 8 muscles over the gait cycle (0 % = heel strike).
- santuz2020/RAW_DATA.RData (MIT): raw treadmill EMG at 1 kHz: the raw-EMG spectrum (Welch PSD,
  median over 8 leg muscles) and each muscle's RMS amplitude (uV).
"""
from __future__ import annotations

import json
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np
import warnings

REFERENCE_FILE = Path(__file__).with_name("reference_curves.json")
# gaitcast muscle code -> column of falisse's EMG.subject1.
FALISSE_EMG = {
    "RF": "Rectus-femoris", "VL": "Vastus-lateralis", "VM": "Vastus-medialis",
    "TA": "Tibialis-anterior", "BF": "Hamstrings-lateralis", "ST": "Hamstrings-medialis",
    "GM": "Gastrocnemius-medialis", "GL": "Gastrocnemius-lateralis", "SO": "Soleus",
    "PL": "Peroneus-longus", "GMED": "Gluteus-medialis", "TFL": "Tensor-fasciae-latae",
    "AL": "Adductor-longus", "PB": "Peroneus-brevis",
}
SANTUZ_MUSCLES = ("RF", "VM", "VL", "ST", "BF", "TA", "GM", "GL")


def build_reference(folder) -> dict:
    import scipy.io as sio  # deferred: scipy (filter design only; a board runs stored coefficients)
    from scipy import signal  # deferred: scipy (filter design only; a board runs stored coefficients)

    folder = Path(folder)
    m = sio.loadmat(folder / "falisse-3dpredictsim" / "ExperimentalData.mat",
                    squeeze_me=True, struct_as_record=False)["ExperimentalData"]
    qs = m.Q.subject1.Qs
    ki = list(qs.colheaders).index("knee_angle")
    knee_all = -np.asarray(qs.all[:, ki, :], float)          # OpenSim flexion negative -> positive
    knee_all = knee_all[:, np.all(np.isfinite(knee_all), axis=0)]
    em = m.EMG.subject1
    heads = list(em.colheaders)
    emg = {}
    for code, col in FALISSE_EMG.items():
        tr = np.asarray(em.all[:, heads.index(col), :], float)
        tr = tr[:, np.all(np.isfinite(tr), axis=0)]
        emg[code] = np.round(tr.mean(axis=1), 6).tolist()

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # rdata: no constructor for R class "EMG" (harmless)
        import rdata  # deferred: rdata (R data files only)
        raw = rdata.read_rda(str(folder / "santuz2020" / "RAW_DATA.RData"))["RAW_DATA"]
    trial = raw[next(iter(raw))]
    e = trial["emg"]
    fs = 1.0 / float(np.median(np.diff(np.asarray(e["time"], float))))
    psds, rms = [], {}
    for code in SANTUZ_MUSCLES:
        x = np.asarray(e[code], float)
        x = x - x.mean()
        f, p = signal.welch(x, fs=fs, nperseg=256)
        band = (f >= 20) & (f <= 450)
        psds.append(p / np.trapezoid(p[band], f[band]))
        hp = signal.sosfiltfilt(signal.butter(4, 20, "highpass", fs=fs, output="sos"), x)
        rms[code] = round(float(np.sqrt(np.mean(hp ** 2))), 3)
    psd = np.median(np.asarray(psds), axis=0)
    cyc = np.asarray(trial["cycles"], float)
    stride = np.diff(cyc[:, 0])
    return {
        "about": "derived from ../shared/data/reference-curves by gaitcast.data.reference.build_reference",
        "phase_points": 100,
        "knee_flexion_deg": {"mean": np.round(knee_all.mean(axis=1), 4).tolist(),
                             "std": np.round(knee_all.std(axis=1), 4).tolist(),
                             "trials": int(knee_all.shape[1]), "source": "falisse-3dpredictsim Q.subject1.Qs knee_angle (sign flipped)"},
        "emg_envelope": {"curves": emg, "source": "falisse-3dpredictsim EMG.subject1 (mean over finite trials)"},
        "raw_emg": {"fs": fs, "freq_hz": np.round(f, 4).tolist(), "psd_norm": np.round(psd, 8).tolist(),
                    "rms_uv": rms, "stance_fraction": round(float(np.mean((cyc[:, 1] - cyc[:, 0])[:-1] / stride)), 4),
                    "stride_s": round(float(stride.mean()), 4),
                    "source": "santuz2020 RAW_DATA ID0012_TW_01 (Welch, nperseg 256, median over 8 muscles)"},
    }


@lru_cache(maxsize=1)
def load_reference() -> dict:
    return json.loads(REFERENCE_FILE.read_text())


if __name__ == "__main__":
    ref = build_reference(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/reference-curves")
    REFERENCE_FILE.write_text(json.dumps(ref, indent=1) + "\n")
    print(f"wrote {REFERENCE_FILE}")
