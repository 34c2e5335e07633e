"""CSV recordings (one file per recording; see docs/data-format.md for the convention).

    # subject=S01 trial=walk1 speed_kmh=3.0 fs=1000
    time,RF,BF,VM,ST,knee
    0.000,0.012,-0.003,0.008,0.001,4.2

EMG columns are named by muscle code; the knee angle column is `knee` (or `knee_angle`), degrees,
flexion positive, on the same rows as the EMG. Other labs' spellings (`time_s`, `knee_flex_deg`,
`EMG_RF`, `R_RF`, ...) are recognised, and anything else mapped explicitly (gaitcast.data.columns). The rate is the `fs` comment or 1 / the median step
of a `time` column (seconds). An empty knee field is NaN (reported); an empty EMG field is an error.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from gaitcast.data.columns import name_from, parse_mapping, resolve
from gaitcast.data.recording import Dataset, Recording
from gaitcast.errors import DataError
from gaitcast.data.labels import angle_on_emg_timeline



def read_csv_file(path, fs: float | None = None, columns=None, subject_from: str | None = None,
                  trial_from: str | None = None) -> Recording:
    """One CSV recording. `columns`: an explicit mapping (gaitcast.data.columns.parse_mapping) on
    top of the recognised spellings; `subject_from`/`trial_from`: regular expressions on the file
    name for files without comment lines."""
    if isinstance(columns, str):
        columns = parse_mapping(columns)
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8-sig", errors="replace").splitlines()
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc})") from None
    meta = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        for k, v in re.findall(r"(\w+)\s*=\s*([^\s,]+)", lines[i]):
            meta[k.lower()] = v
        i += 1
    if i >= len(lines):
        raise DataError(f"{path}: no header row (expected e.g. 'time,RF,BF,knee')")
    cols = [c.strip() for c in lines[i].split(",")]
    cm = resolve(cols, columns, str(path))
    knee, tcol, emg_idx, names = [cm.knee], cm.time, list(cm.emg), list(cm.channels)
    body = lines[i + 1:]
    while body and not body[-1].strip():
        body.pop()
    if len(body) < 2:
        raise DataError(f"{path}: truncated: no data rows after the header")
    data = np.full((len(body), len(cols)), np.nan)
    for r, ln in enumerate(body):
        f = ln.split(",")
        if len(f) != len(cols):
            raise DataError(f"{path}:{i + 2 + r}: {len(f)} fields, the header has {len(cols)}")
        for j, s in enumerate(f):
            s = s.strip()
            if s:
                try:
                    data[r, j] = float(s)
                except ValueError:
                    raise DataError(f"{path}:{i + 2 + r}: field {cols[j]!r} is not a number: {s!r}") from None
    emg = data[:, emg_idx]
    if np.isnan(emg).any():
        r = int(np.argwhere(np.isnan(emg))[0][0])
        raise DataError(f"{path}:{i + 2 + r}: empty EMG field; every row needs every EMG value")
    rate = fs or (float(meta["fs"]) if "fs" in meta else None)
    if rate is None and tcol is not None:
        dt = np.median(np.diff(data[:, tcol]))
        if not dt > 0:
            raise DataError(f"{path}: the time column does not increase")
        rate = round(1.0 / dt, 6)
    if rate is None:
        raise DataError(f"{path}: unknown sampling rate: add a 'time' column (s) or a '# fs=1000' line")
    speed = float(meta["speed_kmh"]) if "speed_kmh" in meta else None
    return Recording(emg.astype(np.float32), rate, data[:, knee[0]], rate, tuple(names),
                     meta.get("subject") or name_from(subject_from, path.stem, "subject") or path.stem,
                     meta.get("trial") or name_from(trial_from, path.stem, "trial") or "1", speed,
                     {"source": str(path), "format": "csv"})


def load_csv(path, fs: float | None = None, columns=None, subject_from: str | None = None,
             trial_from: str | None = None) -> Dataset:
    p = Path(path)
    files = [p] if p.is_file() else sorted(p.glob("*.csv"))
    if not files:
        raise DataError(f"{p}: no .csv files")
    if isinstance(columns, str):
        columns = parse_mapping(columns)
    return Dataset([read_csv_file(f, fs, columns, subject_from, trial_from) for f in files],
                   {"source": str(p), "format": "csv"})


def write_csv(rec: Recording, path) -> Path:
    """Write a recording in the CSV convention (the angle is resampled onto the EMG rows)."""
    path = Path(path)
    a = angle_on_emg_timeline(rec)
    t = np.arange(rec.emg.shape[0]) / rec.emg_fs
    with open(path, "w") as f:
        sp = f" speed_kmh={rec.speed_kmh:g}" if rec.speed_kmh is not None else ""
        f.write(f"# subject={rec.subject} trial={rec.trial}{sp} fs={rec.emg_fs:g}\n")
        f.write(",".join(["time", *rec.channels, "knee"]) + "\n")
        for k in range(t.size):
            ang = "" if np.isnan(a[k]) else f"{a[k]:.4f}"
            f.write(f"{t[k]:.6f}," + ",".join(f"{v:.6g}" for v in rec.emg[k]) + f",{ang}\n")
    return path
