"""The native dataset format: a folder with `manifest.json` and one compressed `.npz` per recording.

See docs/data-format.md. The manifest is the index (names, rates, shapes, metadata), so a dataset can
be listed without touching the arrays, and every array is checked against it when loaded.
"""
from __future__ import annotations

import json
import re
import warnings
import zipfile
from pathlib import Path

import numpy as np

from gaitcast.data.recording import Dataset, Recording
from gaitcast.errors import DataError

FORMAT_NAME = "gaitcast-dataset"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"


def _file_name(rec: Recording) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", f"{rec.subject}__{rec.trial}") + ".npz"


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def save_dataset(ds: Dataset, folder) -> Path:
    """Write `ds` as a native dataset folder (created if missing). An existing manifest is replaced,
    and the recording files it listed that the new dataset does not have are removed, so a folder
    never mixes two generations (other files are left alone)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        old = {e["file"] for e in read_manifest(folder)["recordings"]} if (folder / MANIFEST).exists() else set()
    except (DataError, KeyError, TypeError):
        old = set()
    entries = []
    for rec in ds:
        name = _file_name(rec)
        np.savez_compressed(folder / name, emg=rec.emg, angle=rec.angle)
        entries.append({"file": name, "subject": rec.subject, "trial": rec.trial,
                        "speed_kmh": rec.speed_kmh, "channels": list(rec.channels),
                        "emg_fs": rec.emg_fs, "angle_fs": rec.angle_fs,
                        "n_emg": int(rec.emg.shape[0]), "n_angle": int(rec.angle.size),
                        "meta": _jsonable(rec.meta)})
    manifest = {"format": FORMAT_NAME, "version": FORMAT_VERSION,
                "meta": _jsonable(ds.manifest.get("meta", ds.manifest)), "recordings": entries}
    tmp = folder / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    tmp.replace(folder / MANIFEST)  # atomic: a crash never leaves a half-written manifest
    for name in old - {e["file"] for e in entries}:
        if "/" not in name and name.endswith(".npz"):
            (folder / name).unlink(missing_ok=True)
    return folder


def is_native(path) -> bool:
    return (Path(path) / MANIFEST).is_file()


def read_manifest(folder) -> dict:
    path = Path(folder) / MANIFEST
    try:
        m = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"{folder}: not a native gaitcast dataset (no {MANIFEST}); "
                        "create one with `gaitcast synth --out DIR` or name another --format") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: corrupt manifest ({exc}); regenerate the dataset") from None
    if m.get("format") != FORMAT_NAME:
        raise DataError(f"{path}: 'format' is {m.get('format')!r}, expected {FORMAT_NAME!r}")
    if m.get("version") != FORMAT_VERSION:
        raise DataError(f"{path}: format version {m.get('version')!r} is not supported "
                        f"(this gaitcast reads version {FORMAT_VERSION}); upgrade gaitcast or re-export")
    if not isinstance(m.get("recordings"), list):
        raise DataError(f"{path}: 'recordings' must be a list of recording entries")
    return m


def load_native(folder) -> Dataset:
    folder = Path(folder)
    m = read_manifest(folder)
    listed = {e.get("file") for e in m.get("recordings", []) if isinstance(e, dict)}
    extra = sorted(p.name for p in folder.glob("*.npz") if p.name not in listed)
    if extra:
        warnings.warn(f"{folder}: {len(extra)} .npz file(s) not listed in {MANIFEST} are ignored "
                      f"({', '.join(extra[:3])}{', ...' if len(extra) > 3 else ''}); the manifest is the "
                      "index: regenerate the dataset or remove them", stacklevel=2)
    recs = []
    for i, e in enumerate(m["recordings"]):
        where = f"{folder / MANIFEST} recording #{i}"
        try:
            fname, channels = e["file"], e["channels"]
            n_emg, n_angle = int(e["n_emg"]), int(e["n_angle"])
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{where}: missing or bad field {exc}; regenerate the manifest") from None
        f = folder / fname
        try:
            with np.load(f) as z:
                emg, angle = z["emg"], z["angle"]
        except FileNotFoundError:
            raise DataError(f"{where}: file {f} is missing") from None
        except (zipfile.BadZipFile, KeyError, ValueError, OSError, EOFError) as exc:
            raise DataError(f"{f}: truncated or corrupt recording file ({exc}); regenerate it") from None
        if emg.ndim != 2 or emg.shape != (n_emg, len(channels)):
            raise DataError(f"{f}: emg has shape {emg.shape} but the manifest says "
                            f"({n_emg}, {len(channels)}) for channels {channels}; the file and the "
                            "manifest do not match (regenerate the dataset)")
        if angle.shape != (n_angle,):
            raise DataError(f"{f}: angle has shape {angle.shape} but the manifest says ({n_angle},)")
        recs.append(Recording(emg, e["emg_fs"], angle, e["angle_fs"], tuple(channels),
                              e["subject"], e["trial"], e.get("speed_kmh"), e.get("meta") or {}))
    return Dataset(recs, {"meta": m.get("meta", {}), "source": str(folder), "format": "native"})
