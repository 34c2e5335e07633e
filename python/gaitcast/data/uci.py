"""Loader for the UCI "EMG dataset in Lower Limb" text files (Biometrics DataLOG MWX8 export).

Columns are always RF, BF, VM, ST (sEMG, mV) and FX (knee goniometer, deg), 1000 Hz, optionally a 6th
digital event column. Variations handled (../shared/data/README.md): Latin-1 with CRLF; 6 or 7 header
lines then a blank line; goniometer sign and offset differing between files; a goniometer declared
"extrapolated from 50" Hz that runs a few rows past the EMG (rows with empty EMG fields: trimmed);
stray non-numeric tokens (row dropped, counted, bridged); standing pauses; motion artefact.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from gaitcast.data.recording import Dataset, Recording
from gaitcast.errors import DataError
from gaitcast.data.labels import _still_mask

UCI_CHANNELS = ("RF", "BF", "VM", "ST")
UCI_FS = 1000.0
MAX_BAD_FRACTION = 0.01
_HEADER_RE = re.compile(r"^(File Name:|Channel \d+:|Digitals combined)")


def looks_like_uci(path) -> bool:
    try:
        with open(path, "rb") as f:
            head = f.read(600).decode("latin-1")
    except OSError:
        return False
    lines = [ln.strip() for ln in head.splitlines()[:3]]
    return bool(lines) and lines[0].startswith("File Name:") and any(
        ln.startswith("Channel") for ln in lines[1:])


def _normalise_goniometer(fx: np.ndarray, fs: float) -> tuple[np.ndarray, dict]:
    """Flexion positive, standing value near 0 deg.

    Sign: walking spends most of the cycle near extension with a short excursion into swing flexion,
    so the distribution's long tail points towards flexion. Offset: the median of still stretches
    (standing) when there are at least 0.5 s of them, else the 5th percentile (stance extension).
    """
    med = np.median(fx)
    lo, hi = np.percentile(fx, [1, 99])
    flipped = (hi - med) < (med - lo)
    x = -fx if flipped else fx.copy()
    still = _still_mask(x, int(0.5 * fs), 2.0)
    if still.sum() >= 0.5 * fs:
        offset, how = float(np.median(x[still])), "median of standing stretches"
    else:
        offset, how = float(np.percentile(x, 5)), "5th percentile (no standing stretch found)"
    return x - offset, {"goniometer_flipped": bool(flipped), "goniometer_offset_deg": round(offset, 3),
                        "goniometer_zero": how}


def read_uci_file(path) -> Recording:
    path = Path(path)
    try:
        text = path.read_bytes().decode("latin-1")
    except OSError as exc:
        raise DataError(f"{path}: cannot read ({exc})") from None
    lines = text.splitlines()
    blank = next((i for i, ln in enumerate(lines[:20]) if not ln.strip()), None)
    if blank is None or blank == 0 or not lines[0].startswith("File Name:"):
        raise DataError(f"{path}: not a UCI lower-limb file (expected 'File Name:' and 'Channel' header "
                        "lines, then a blank line, within the first 20 lines)")
    header = [ln.strip() for ln in lines[:blank]]
    if not any(h.startswith("Channel") for h in header):
        raise DataError(f"{path}: no 'Channel N:' header line; is this a UCI DataLOG export?")
    # Header lines of other kinds (seen nowhere yet) are kept, not fatal: the column order is fixed.
    extra_header = [h for h in header if not _HEADER_RE.match(h)]
    extrapolated = any("extrapolated from 50" in h for h in header)
    first_data_line = blank + 2  # 1-based line number of the first data row
    rows = lines[blank + 1:]
    while rows and not rows[-1].replace("\t", "").strip():  # trailing empty rows
        rows.pop()
    n = len(rows)
    if n < 2:
        raise DataError(f"{path}: truncated file: no data rows after the header")
    data = np.full((n, 5), np.nan)
    emg_empty = np.zeros(n, bool)
    bad = []
    for i, ln in enumerate(rows):
        f = ln.split("\t")
        f5 = [s.strip() for s in f[:5]] + [""] * max(0, 5 - len(f))
        if not any(f5[:4]) and f5[4]:
            emg_empty[i] = True
            try:
                data[i, 4] = float(f5[4])
            except ValueError:
                bad.append(i)
            continue
        try:
            data[i] = [float(s) for s in f5]
        except ValueError:
            bad.append(i)
    # Goniometer overrun: rows after the last complete EMG row with empty EMG fields are trimmed.
    ok_rows = np.flatnonzero(~emg_empty)
    if ok_rows.size == 0:
        raise DataError(f"{path}: no row has EMG values")
    last = int(ok_rows[-1]) + 1
    overrun = n - last
    data, emg_empty = data[:last], emg_empty[:last]
    bad = [b for b in bad if b < last] + [int(i) for i in np.flatnonzero(emg_empty)]
    bad = sorted(set(bad))
    if bad:
        first = bad[0]
        where = f"first at line {first_data_line + first}: {rows[first][:60]!r}"
        if len(bad) > MAX_BAD_FRACTION * last:
            raise DataError(f"{path}: {len(bad)} of {last} data rows ({100 * len(bad) / last:.1f} %) are "
                            f"garbled or incomplete, more than the 1 % allowed; {where}. Repair the file")
        warnings.warn(f"{path}: dropped {len(bad)} garbled or incomplete row(s) of {last} ({where}); "
                      "their samples are bridged by linear interpolation to keep the clock", stacklevel=3)
        good = np.setdiff1d(np.arange(last), bad)
        for c in range(5):
            data[bad, c] = np.interp(bad, good, data[good, c])
    angle, gon = _normalise_goniometer(data[:, 4], UCI_FS)
    m = re.match(r"^(\d+)([AN])(.*)$", path.stem)
    subject, trial = (m.group(1) + m.group(2), m.group(3) or "1") if m else (path.stem, "1")
    meta = {"source": str(path), "format": "uci", "units": "mV", "header_lines": blank,
            "digital_column": any(len(r.split("\t")) > 5 and r.split("\t")[5].strip() for r in rows[:5]),
            "goniometer_declared_50hz": extrapolated, "goniometer_overrun_rows": overrun,
            "bad_rows": len(bad), "extra_header_lines": extra_header, **gon}
    return Recording(data[:, :4].astype(np.float32), UCI_FS, angle, UCI_FS, UCI_CHANNELS, subject, trial,
                     None, meta)


def load_uci(path) -> Dataset:
    """One UCI file, or every UCI file in a folder (searched recursively, in name order)."""
    p = Path(path)
    if p.is_file():
        files = [p]
    else:
        files = sorted((f for f in p.rglob("*") if f.is_file() and f.suffix.lower() == ".txt"
                        and looks_like_uci(f)), key=lambda f: (f.parent.as_posix(), _natural(f.stem)))
        if not files:
            raise DataError(f"{p}: no UCI lower-limb .txt files found")
    return Dataset([read_uci_file(f) for f in files], {"source": str(p), "format": "uci"})


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]
