"""The recording model: raw sEMG and knee angle on one clock, and a dataset of recordings.

A `Recording` holds raw sEMG (float32, samples x channels) with its rate and the knee angle in
degrees (flexion positive) with its own rate; both streams start at t = 0 on one clock. Channel
names are muscle codes (`MUSCLES`). Construction validates everything a loader could get wrong, so
a malformed recording fails where it is made, not later as a silently wrong label.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Iterable, Iterator

import numpy as np

from gaitcast.errors import DataError

# Muscle codes gaitcast knows (lower limb). Why a closed list: a typo such as "VLL" must be an error,
# not a new muscle that silently gets no reference envelope or mask.
MUSCLES: dict[str, str] = {
    "RF": "rectus femoris", "VL": "vastus lateralis", "VM": "vastus medialis",
    "VI": "vastus intermedius", "TA": "tibialis anterior", "BF": "biceps femoris",
    "ST": "semitendinosus", "SM": "semimembranosus", "GM": "gastrocnemius medialis",
    "GL": "gastrocnemius lateralis", "SO": "soleus", "PL": "peroneus longus",
    "PB": "peroneus brevis", "GMAX": "gluteus maximus", "GMED": "gluteus medius",
    "TFL": "tensor fasciae latae", "AL": "adductor longus", "SAR": "sartorius",
    "GRA": "gracilis",
}
DEFAULT_CHANNELS = ("RF", "VL", "VM", "TA", "BF", "ST", "GM", "GL")


def check_channels(channels: Iterable[str], where: str = "") -> tuple[str, ...]:
    """Validate muscle codes: known, upper case, unique. Returns them as a tuple."""
    chans = tuple(str(c).strip().upper() for c in channels)
    prefix = f"{where}: " if where else ""
    if not chans:
        raise DataError(f"{prefix}no EMG channels given; name them with muscle codes such as RF,VL,BF")
    unknown = [c for c in chans if c not in MUSCLES]
    if unknown:
        raise DataError(f"{prefix}unknown muscle name(s) {unknown}; use codes from "
                        f"{', '.join(MUSCLES)} (see docs/data-format.md)")
    dup = sorted({c for c in chans if chans.count(c) > 1})
    if dup:
        raise DataError(f"{prefix}channel(s) {dup} appear more than once; each muscle once per recording")
    return chans


@dataclass
class Recording:
    """One trial: raw sEMG `emg` (n, C) float32 at `emg_fs` Hz and knee `angle` (m,) in degrees
    (flexion positive) at `angle_fs` Hz, both starting at t = 0."""

    emg: np.ndarray
    emg_fs: float
    angle: np.ndarray
    angle_fs: float
    channels: tuple[str, ...]
    subject: str
    trial: str
    speed_kmh: float | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        where = f"recording {self.subject}/{self.trial}"
        self.channels = check_channels(self.channels, where)
        emg = np.asarray(self.emg)
        if emg.ndim != 2:
            raise DataError(f"{where}: emg must be a (samples, channels) array, got shape {emg.shape}")
        if emg.shape[1] != len(self.channels):
            raise DataError(f"{where}: emg has {emg.shape[1]} columns but {len(self.channels)} channel "
                            f"names {list(self.channels)}; the names must match the columns one to one")
        self.emg = np.ascontiguousarray(emg, dtype=np.float32)
        self.angle = np.ascontiguousarray(np.asarray(self.angle, dtype=np.float64).reshape(-1))
        for name in ("emg_fs", "angle_fs"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0):
                raise DataError(f"{where}: {name} must be a positive rate in Hz, got {v}")
            setattr(self, name, v)
        if self.emg.shape[0] < 2 or self.angle.size < 2:
            raise DataError(f"{where}: empty or truncated recording ({self.emg.shape[0]} EMG samples, "
                            f"{self.angle.size} angle samples)")
        bad = ~np.isfinite(self.emg)
        if bad.any():
            raise DataError(f"{where}: {int(bad.sum())} non-finite EMG value(s) (first at sample "
                            f"{int(np.argwhere(bad)[0][0])}); repair or cut the recording")
        nan_angle = int(np.count_nonzero(~np.isfinite(self.angle)))
        if nan_angle == self.angle.size:
            raise DataError(f"{where}: the knee angle is all NaN; check the angle channel name")
        if nan_angle:
            # Labels treat cycles touching NaN as invalid; warn so the loss is visible.
            warnings.warn(f"{where}: knee angle has {nan_angle} NaN sample(s) of {self.angle.size}; "
                          "gait cycles containing them are excluded from labels", stacklevel=3)
        self.subject, self.trial = str(self.subject), str(self.trial)
        if self.speed_kmh is not None:
            self.speed_kmh = float(self.speed_kmh)
        self.meta = dict(self.meta or {})

    @property
    def n_channels(self) -> int:
        return self.emg.shape[1]

    @property
    def duration_s(self) -> float:
        return self.emg.shape[0] / self.emg_fs

    @property
    def key(self) -> str:
        return f"{self.subject}/{self.trial}"

    def summary(self) -> dict:
        return {"subject": self.subject, "trial": self.trial, "speed_kmh": self.speed_kmh,
                "channels": list(self.channels), "emg_fs": self.emg_fs, "angle_fs": self.angle_fs,
                "n_emg": int(self.emg.shape[0]), "n_angle": int(self.angle.size),
                "duration_s": round(self.duration_s, 3), "meta": self.meta}


class Dataset:
    """Ordered recordings plus a manifest (dataset-level metadata, e.g. the generator's config)."""

    def __init__(self, recordings: Iterable[Recording], manifest: dict | None = None):
        self.recordings: list[Recording] = list(recordings)
        self.manifest: dict = dict(manifest or {})
        keys = [r.key for r in self.recordings]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise DataError(f"dataset: recording(s) {dup} appear twice; subject/trial pairs must be unique")

    def __len__(self) -> int:
        return len(self.recordings)

    def __iter__(self) -> Iterator[Recording]:
        return iter(self.recordings)

    def __getitem__(self, i) -> Recording:
        return self.recordings[i]

    def subjects(self) -> list[str]:
        """Subjects in first-appearance order."""
        return list(dict.fromkeys(r.subject for r in self.recordings))

    def select(self, subjects=None, trials=None) -> "Dataset":
        """A sub-dataset; `subjects`/`trials` are iterables of names (None = all). Unknown names are
        an error, so a misspelt hold-out subject cannot silently select nothing."""
        def norm(v):
            return None if v is None else ([v] if isinstance(v, str) else [str(x) for x in v])
        subjects, trials = norm(subjects), norm(trials)
        if subjects is not None:
            missing = sorted(set(subjects) - set(self.subjects()))
            if missing:
                raise DataError(f"dataset has no subject(s) {missing}; it has {self.subjects()}")
        if trials is not None:
            have = {r.trial for r in self.recordings}
            missing = sorted(set(trials) - have)
            if missing:
                raise DataError(f"dataset has no trial(s) {missing}; it has {sorted(have)}")
        recs = [r for r in self.recordings
                if (subjects is None or r.subject in subjects) and (trials is None or r.trial in trials)]
        return Dataset(recs, self.manifest)

    def __repr__(self) -> str:
        return f"Dataset({len(self)} recordings, subjects={self.subjects()})"
