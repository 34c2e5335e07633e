"""`load_dataset(path, format=None)`: one entry point for every supported format, auto-detected.

Detection: a folder with manifest.json is native; a .c3d file (or a folder of them) is C3D; a .csv
file (or folder of them) is CSV; a text file whose header starts with the Biometrics DataLOG lines
("File Name:", "Channel N: ...") or a folder of such files is UCI.
"""
from __future__ import annotations

from pathlib import Path

from gaitcast.data.recording import Dataset
from gaitcast.errors import DataError
from gaitcast.data import native, uci
from gaitcast.data.c3d import load_c3d
from gaitcast.data.csvfmt import load_csv
from gaitcast.data.native import load_native
from gaitcast.data.uci import load_uci

FORMATS = ("native", "uci", "csv", "c3d")


def _files(path: Path, suffixes) -> list[Path]:
    return sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in suffixes)


def detect_format(path) -> str:
    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: no such file or folder; give a dataset folder, a UCI .txt, a .csv or a .c3d file")
    if p.is_dir():
        if native.is_native(p):
            return "native"
        if _files(p, {".c3d"}):
            return "c3d"
        if _files(p, {".csv"}):
            return "csv"
        if any(uci.looks_like_uci(f) for f in p.rglob("*.txt")):
            return "uci"
        raise DataError(f"{p}: no recognisable dataset (no manifest.json, .c3d, .csv or UCI .txt files); "
                        "name the format with --format native|uci|csv|c3d")
    suf = p.suffix.lower()
    if suf == ".c3d":
        return "c3d"
    if suf == ".csv":
        return "csv"
    if p.name == "manifest.json":
        return "native"
    if uci.looks_like_uci(p):
        return "uci"
    raise DataError(f"{p}: unrecognised file type; name the format with --format native|uci|csv|c3d")


def load_dataset(path, format: str | None = None, *, columns=None, subject_from: str | None = None,
                 trial_from: str | None = None, **options) -> Dataset:
    """Load a dataset of any supported format (see module docstring); `options` go to the loader.
    `columns` ('knee=KneeFlex,BF=HAM' or a parsed mapping), `subject_from` and `trial_from` (regular
    expressions on file names) are for CSV files, whose headers and names labs write their own way."""
    p = Path(path)
    fmt = (format or detect_format(p)).lower()
    if fmt not in FORMATS:
        raise DataError(f"unknown format {format!r}; choose one of {', '.join(FORMATS)}")
    if not p.exists():
        raise DataError(f"{p}: no such file or folder")
    given = [f"--{n}" for n, v in (("columns", columns), ("subject-from", subject_from),
                                   ("trial-from", trial_from)) if v]
    if given and fmt != "csv":
        raise DataError(f"{' and '.join(given)} apply to CSV files; {p} is {fmt}, whose files name their "
                        "channels and recordings themselves")
    if fmt == "native":
        return load_native(p.parent if p.is_file() else p)
    if fmt == "uci":
        return load_uci(p, **options)
    if fmt == "csv":
        return load_csv(p, columns=columns, subject_from=subject_from, trial_from=trial_from, **options)
    return load_c3d(p, **options)


def pick_recording(ds, key: str | None):
    """The recording named 'SUBJECT/TRIAL' in a dataset (the first one when key is None)."""
    if key is None:
        return ds.recordings[0]
    for r in ds.recordings:
        if f"{r.subject}/{r.trial}" == key:
            return r
    raise DataError(f"no recording {key!r}; the data holds " + ", ".join(f"{r.subject}/{r.trial}" for r in ds.recordings))
