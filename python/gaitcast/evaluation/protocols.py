"""Evaluation protocols: which recordings (or parts of them) train, calibrate and test each fold.

- `loso`: each subject in turn is the target. Training gets every other subject's recordings; the
  target's calibration part is k of its trials *per speed* (the first k in trial order); the target's
  remaining trials are tested. A target with a single recording (UCI) uses `one_recording_split`.
- `one_recording_split`: the first `calib_fraction` of the recording is the target's calibration
  part, cut into `calib_pieces` (3) equal pseudo-trials of which the first k are used; testing runs
  from calib_fraction * n + gap to the end, the same test stretch for every k so the k columns
  compare like with like. The gap is at least one window, so no test window overlaps a calibration
  window (default: window + horizon, so no calibration label lies inside a test window either).
- `paper`: the paper's protocol (Fu et al., Table V caption and Section III): as `loso`, but the
  target's k trials (per speed; one-recording targets: the same calibration pieces) join the
  training set of steps 1-2, and there is no step 3 (no calibration part). The test part is the
  same as `loso`'s for the same k, so the two protocols compare on the same windows. A target trial
  (or piece) without a complete gait cycle cannot be labelled for training and is left out, named in
  the split's notes (`target_trials_without_gait_cycle`).
- `trials`: within one subject, fold f holds out the f-th trial of every speed and trains on the
  others (the paper's 4-fold per-subject validation). A single-recording subject gets blocked
  k-fold over time instead: fold f tests the f-th of `folds` contiguous blocks and trains on the
  rest, with `gap` samples purged on each side of the test block.

Leakage rule: a Split's `train` and `calib` never share a sample with its `test`. The runner hands a
model only `train` and `calib` to fit (normalisation statistics, masks, early-stopping validation all
come from there) and `test` only to predict; `check_disjoint` verifies the sample ranges.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from gaitcast.data.recording import Dataset, Recording
from gaitcast.data.windows import WindowSpec
from gaitcast.errors import ConfigError, DataError
from gaitcast.data.labels import angle_on_emg_timeline, gait_labels

PROTOCOLS = ("loso", "paper", "trials")
TARGET_TRIAL_PROTOCOLS = ("loso", "paper")  # protocols with a target-trials axis k
CALIB_PIECES = 3  # k in {0..3} target trials (Table V's columns)


@dataclass
class Split:
    fold: str                      # stable id, e.g. "S03" (loso) or "S03/f1" (trials)
    target: str                    # the target (tested) subject
    k: int                         # number of target trials (pieces) in `calib`
    train: list[Recording]
    calib: list[Recording]
    test: list[Recording]
    notes: dict = field(default_factory=dict)


def _natural(s: str):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", s)]


def source_range(rec: Recording) -> tuple[str, int, int]:
    """(original recording key, first EMG sample, end sample) this recording covers."""
    src = rec.meta.get("split_source")
    if src:
        return src["key"], int(src["start"]), int(src["end"])
    return rec.key, 0, int(rec.emg.shape[0])


def slice_recording(rec: Recording, start: int, end: int, part: str) -> Recording:
    """EMG samples [start, end) of `rec` and the angle over the same time span, as a new recording
    whose trial name says which part it is (meta["split_source"] records the original sample range)."""
    n = rec.emg.shape[0]
    if not (0 <= start < end <= n):
        raise DataError(f"{rec.key}: slice [{start}, {end}) is outside its {n} EMG samples")
    a0 = start * rec.angle_fs / rec.emg_fs
    m = int(np.floor((end - start) * rec.angle_fs / rec.emg_fs + 1e-9))
    angle_fs = rec.angle_fs
    if abs(a0 - round(a0)) < 1e-9 and m >= 2 and round(a0) + m <= rec.angle.size:
        angle = rec.angle[int(round(a0)):int(round(a0)) + m].copy()
    else:
        # The cut falls between angle samples: carry the angle at the EMG rate (the labels'
        # timeline), so the slice's labels equal the original's sample for sample.

        angle, angle_fs = angle_on_emg_timeline(rec)[start:end], rec.emg_fs
    key, s0, _ = source_range(rec)
    meta = dict(rec.meta)
    meta["split_source"] = {"key": key, "start": s0 + start, "end": s0 + end}
    return Recording(rec.emg[start:end], rec.emg_fs, angle, angle_fs, rec.channels, rec.subject,
                     f"{rec.trial}#{part}", rec.speed_kmh, meta)


def gap_samples(fs: float, spec: WindowSpec, gap_s: float | None) -> int:
    L, _, H = spec.samples(fs)
    if gap_s is None:
        return L + H
    g = round(gap_s * fs)
    if g < L:
        raise ConfigError(f"gap {gap_s} s is shorter than one window ({spec.window_s} s): a test window "
                          f"would overlap training samples; use --gap {spec.window_s} or more")
    return g


def one_recording_split(rec: Recording, k: int, calib_fraction: float, spec: WindowSpec,
                        gap_s: float | None = None) -> tuple[list[Recording], Recording]:
    """(calibration pieces used, test part) of a single recording; see the module docstring."""
    if not 0 < calib_fraction < 1:
        raise ConfigError(f"calib_fraction must be between 0 and 1 (e.g. 0.3), got {calib_fraction}")
    if not 0 <= k <= CALIB_PIECES:
        raise ConfigError(f"target trials k must be 0..{CALIB_PIECES} for a one-recording dataset, got {k}")
    n = rec.emg.shape[0]
    c_end = int(round(calib_fraction * n))
    t_start = c_end + gap_samples(rec.emg_fs, spec, gap_s)
    L, _, H = spec.samples(rec.emg_fs)
    if n - t_start < 2 * (L + H):
        raise DataError(f"{rec.key}: {n / rec.emg_fs:.1f} s is too short for calib_fraction {calib_fraction} "
                        f"plus a gap and a test part of at least two windows; use a smaller fraction")
    calib = []
    if k > 0:
        piece = c_end // CALIB_PIECES
        calib = [slice_recording(rec, 0, piece * k, f"calib{k}")]
    return calib, slice_recording(rec, t_start, n, "test")


def _by_subject(ds: Dataset) -> dict[str, list[Recording]]:
    out: dict[str, list[Recording]] = {}
    for r in ds:
        out.setdefault(r.subject, []).append(r)
    return out


def _by_speed(recs: list[Recording]) -> list[list[Recording]]:
    groups: dict = {}
    for r in sorted(recs, key=lambda r: _natural(r.trial)):
        groups.setdefault(r.speed_kmh, []).append(r)
    return [groups[s] for s in sorted(groups, key=lambda v: (v is None, v or 0))]


def _check_targets(ds: Dataset, targets) -> list[str]:
    subs = ds.subjects()
    if targets is None:
        return subs
    targets = [str(t) for t in targets]
    missing = [t for t in targets if t not in subs]
    if missing:
        raise ConfigError(f"unknown subject(s) {missing}; the dataset has {subs}")
    return targets


def loso(ds: Dataset, k: int, targets=None, calib_fraction: float = 0.3, spec: WindowSpec = WindowSpec(),
         gap_s: float | None = None) -> list[Split]:
    """Leave-one-subject-out splits with k target trials per speed (see the module docstring)."""
    subjects = _by_subject(ds)
    if len(subjects) < 2:
        raise DataError(f"loso needs at least 2 subjects, the dataset has {len(subjects)}; "
                        "use --protocol trials for a single subject")
    if k < 0:
        raise ConfigError(f"target trials k must be >= 0, got {k}")
    splits = []
    for t in _check_targets(ds, targets):
        train = [r for s, rs in subjects.items() if s != t for r in rs]
        mine = subjects[t]
        if len(mine) == 1:
            calib, test = one_recording_split(mine[0], k, calib_fraction, spec, gap_s)
            splits.append(Split(t, t, k, train, calib, [test],
                                {"mode": "one-recording", "calib_fraction": calib_fraction}))
            continue
        calib, test = [], []
        for group in _by_speed(mine):
            if k >= len(group):
                raise ConfigError(f"subject {t} has {len(group)} trial(s) at {group[0].speed_kmh} km/h: "
                                  f"k = {k} target trials would leave none to test; use k <= {len(group) - 1}")
            calib += group[:k]
            test += group[k:]
        splits.append(Split(t, t, k, train, calib, test, {"mode": "trials-per-speed"}))
    return splits


def paper(ds: Dataset, k: int, targets=None, calib_fraction: float = 0.3, spec: WindowSpec = WindowSpec(),
          gap_s: float | None = None) -> list[Split]:
    """The paper's protocol: `loso`'s folds with the target's k trials moved into training (no
    calibration part, so no step 3); see the module docstring."""
    out = []
    for s in loso(ds, k, targets, calib_fraction, spec, gap_s):
        # Training labels are per gait cycle; a target trial (or calibration piece) without a complete
        # one cannot be a training recording for any model, so it is left out and the split says so.
        usable = [r for r in s.calib if _has_gait_cycle(r)]
        notes = dict(s.notes, mode=f"paper ({s.notes['mode']})", target_trials_in_training=len(usable))
        if len(usable) < len(s.calib):
            notes["target_trials_without_gait_cycle"] = [r.key for r in s.calib if r not in usable]
        out.append(Split(s.fold, s.target, s.k, s.train + usable, [], s.test, notes))
    return out


def _has_gait_cycle(rec: Recording) -> bool:
    try:
        gait_labels(rec)
    except DataError:
        return False
    return True


def trials(ds: Dataset, targets=None, folds: int | None = None, spec: WindowSpec = WindowSpec(),
           gap_s: float | None = None) -> list[Split]:
    """Within-subject k-fold splits (see the module docstring)."""
    splits = []
    for t in _check_targets(ds, targets):
        mine = [r for r in ds if r.subject == t]
        if len(mine) == 1:
            splits += _blocked_folds(mine[0], folds or 4, spec, gap_s)
            continue
        groups = _by_speed(mine)
        n_f = min(len(g) for g in groups)
        if folds is not None and folds > n_f:
            raise ConfigError(f"subject {t} has only {n_f} trial(s) at some speed; use --folds {n_f} or fewer")
        n_f = folds or n_f
        if n_f < 2:
            raise DataError(f"subject {t} has one trial at some speed: the trials protocol needs >= 2 per speed")
        for f in range(n_f):
            test = [g[f] for g in groups]
            train = [r for g in groups for i, r in enumerate(g) if i != f]
            splits.append(Split(f"{t}/f{f}", t, 0, train, [], test, {"mode": "trial-folds", "fold": f}))
    return splits


def _blocked_folds(rec: Recording, folds: int, spec: WindowSpec, gap_s) -> list[Split]:
    if folds < 2:
        raise ConfigError(f"folds must be >= 2, got {folds}")
    n = rec.emg.shape[0]
    g = gap_samples(rec.emg_fs, spec, gap_s)
    L, _, H = spec.samples(rec.emg_fs)
    edges = np.linspace(0, n, folds + 1).astype(np.int64)
    out = []
    for f in range(folds):
        a, b = int(edges[f]), int(edges[f + 1])
        if b - a < 2 * (L + H):
            raise DataError(f"{rec.key}: {folds} folds leave blocks shorter than two windows; use fewer folds")
        train = []
        if a - g > 2 * (L + H):
            train.append(slice_recording(rec, 0, a - g, f"train{f}a"))
        if n - (b + g) > 2 * (L + H):
            train.append(slice_recording(rec, b + g, n, f"train{f}b"))
        out.append(Split(f"{rec.subject}/f{f}", rec.subject, 0, train, [],
                         [slice_recording(rec, a, b, f"test{f}")], {"mode": "blocked-folds", "fold": f}))
    return out


def check_disjoint(split: Split, min_gap: int = 0) -> None:
    """Raise if any test sample is within `min_gap` samples of a train or calibration sample of the
    same original recording (the leakage rule as data)."""
    used = [source_range(r) for r in split.train + split.calib]
    for r in split.test:
        key, a, b = source_range(r)
        for k2, c, d in used:
            if k2 == key and a < d + min_gap and c < b + min_gap:
                raise DataError(f"fold {split.fold}: test part {r.key} [{a}, {b}) overlaps or comes within "
                                f"{min_gap} samples of training part [{c}, {d}) of {key}")


def make_splits(ds: Dataset, protocol: str, k: int = 0, targets=None, calib_fraction: float = 0.3,
                folds: int | None = None, spec: WindowSpec = WindowSpec(), gap_s: float | None = None):
    if protocol == "loso":
        out = loso(ds, k, targets, calib_fraction, spec, gap_s)
    elif protocol == "paper":
        out = paper(ds, k, targets, calib_fraction, spec, gap_s)
    elif protocol == "trials":
        out = trials(ds, targets, folds, spec, gap_s)
    else:
        raise ConfigError(f"unknown protocol {protocol!r}; use one of {PROTOCOLS}")
    for s in out:
        L, _, _ = spec.samples((s.test or s.train)[0].emg_fs)
        check_disjoint(s, min_gap=L)  # no test window may contain a training sample
    return out
