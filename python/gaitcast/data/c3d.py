"""C3D recordings via ezc3d: analog EMG channels plus a knee angle (analog channel or point output).

Channels are chosen by name. EMG: analog labels whose tokens (split at non-letters, an EMG prefix and
a one-letter side dropped) contain a muscle code, e.g. "EMG_RF", "R RF", "L.VL"; or the `emg` list.
Knee: `knee` names an analog label or a point label; by default the first analog label containing
"knee", else a point such as "RKneeAngles" (Plug-in Gait output; its X component is flexion).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from gaitcast.data.recording import MUSCLES, Dataset, Recording
from gaitcast.errors import DataError


def _muscle_of(label: str) -> str | None:
    toks = [t for t in re.split(r"[^A-Za-z]+", label.upper()) if t and t not in ("EMG", "R", "L", "RIGHT", "LEFT")]
    hits = [t for t in toks if t in MUSCLES]
    if not hits:  # "RRF" / "LVL": side letter glued to the code
        hits = [t[1:] for t in toks if t[:1] in "RL" and t[1:] in MUSCLES]
    return hits[0] if len(hits) == 1 else None


def read_c3d_file(path, emg=None, knee=None, side: str | None = None) -> Recording:
    import ezc3d  # deferred: ezc3d (c3d extra)

    path = Path(path)
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises plain RuntimeError/IOError for corrupt files
        raise DataError(f"{path}: cannot read C3D ({exc}); is the file complete?") from None
    par = c["parameters"]
    alabels = [s.strip() for s in par["ANALOG"]["LABELS"]["value"]]
    plabels = [s.strip() for s in par["POINT"]["LABELS"]["value"]]
    arate = float(np.ravel(par["ANALOG"]["RATE"]["value"])[0]) if alabels else 0.0
    prate = float(np.ravel(par["POINT"]["RATE"]["value"])[0])
    analogs = np.asarray(c["data"]["analogs"])[0] if alabels else np.zeros((0, 0))
    if emg is None:
        picks = [(j, _muscle_of(lb)) for j, lb in enumerate(alabels)]
        picks = [(j, m) for j, m in picks if m and "KNEE" not in alabels[j].upper()]
    else:
        picks = []
        for name in emg:
            if name not in alabels:
                raise DataError(f"{path}: no analog channel {name!r}; it has {alabels}")
            m = _muscle_of(name)
            if m is None:
                raise DataError(f"{path}: cannot tell the muscle of analog channel {name!r}; rename it with "
                                "a muscle code (e.g. EMG_RF)")
            picks.append((alabels.index(name), m))
    if not picks:
        raise DataError(f"{path}: no EMG channel found among analog labels {alabels}; name them with "
                        "muscle codes or pass emg=[...]")
    emg_data = analogs[[j for j, _ in picks]].T
    if knee is None:
        ka = [lb for lb in alabels if "KNEE" in lb.upper()]
        kp = [lb for lb in plabels if "KNEEANGLE" in lb.upper().replace(" ", "").replace("_", "")]
        if side:
            kp = [lb for lb in kp if lb.upper().startswith(side.upper())] or kp
        knee = ka[0] if ka else (kp[0] if kp else None)
        if knee is None:
            raise DataError(f"{path}: no knee-angle channel found (analog {alabels}, points {plabels}); "
                            "pass knee=NAME")
    if knee in alabels:
        angle, afs = analogs[alabels.index(knee)].astype(float), arate
    elif knee in plabels:
        angle, afs = np.asarray(c["data"]["points"])[0, plabels.index(knee)].astype(float), prate
    else:
        raise DataError(f"{path}: knee channel {knee!r} is neither an analog ({alabels}) nor a point ({plabels})")
    m = re.match(r"^(.*?)[_-](.+)$", path.stem)
    subject, trial = (m.group(1), m.group(2)) if m else (path.stem, "1")
    return Recording(emg_data.astype(np.float32), arate, angle, afs, tuple(mm for _, mm in picks), subject,
                     trial, None, {"source": str(path), "format": "c3d", "knee_channel": knee,
                                   "emg_labels": [alabels[j] for j, _ in picks]})


def load_c3d(path, emg=None, knee=None, side=None) -> Dataset:
    p = Path(path)
    files = [p] if p.is_file() else sorted(p.glob("*.c3d"))
    if not files:
        raise DataError(f"{p}: no .c3d files")
    return Dataset([read_c3d_file(f, emg, knee, side) for f in files], {"source": str(p), "format": "c3d"})
