"""The experiment grid: models x variants x thresholds x target trials x folds x seeds.

Declared in a TOML file (`[grid]` table, keys as `GridSpec` fields; see experiments/*.toml) and/or on
the command line (command-line values win). `expand` resolves it against the dataset into units,
one per training run; each unit's identity is the SHA-256 of its canonical JSON (`unit_hash`), so a
unit's result is found again whatever order or machine produced it.

Axes that do not apply collapse instead of multiplying runs: only the proposed model has variants,
only a model that uses the activation mask (proposed with B or C) has thresholds, and the trials
protocol has no target trials (k = 0).
"""
from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from gaitcast.errors import ConfigError
from gaitcast.evaluation import protocols
from gaitcast.evaluation.models import normalise_variant, uses_mask, resolve
from gaitcast.data.windows import WindowSpec
import numpy as np

UNIT_SCHEMA = 1
THRESHOLDS = ("q1", "mean", "q3")


@dataclass
class GridSpec:
    data: str = ""
    format: str | None = None
    data_options: dict = field(default_factory=dict)  # load_dataset options: columns, subject_from, trial_from
    protocol: str = "loso"
    models: list = field(default_factory=lambda: ["proposed", "baseline"])
    variants: list = field(default_factory=lambda: ["ABC"])
    thresholds: list = field(default_factory=lambda: ["mean"])
    target_trials: list = field(default_factory=lambda: [1])
    seeds: list = field(default_factory=lambda: [0])
    subjects: list | None = None          # target subjects (None = all)
    epochs: int | None = None             # None = the training config's default
    calib_fraction: float = 0.3
    gap_s: float | None = None            # None = window + horizon
    folds: int | None = None              # trials protocol (None = trials per speed / 4 blocks)
    window_s: float = 1.0
    stride_s: float = 0.05
    horizon_s: float = 0.05
    reference: str = "baseline"           # the model the paired test compares against
    train: dict = field(default_factory=dict)  # extra training-config overrides, passed through
    part: list = field(default_factory=list)   # sub-grids ([[grid.part]]): the grid is their union

    def validate(self) -> "GridSpec":
        if not self.data:
            raise ConfigError("no dataset: give --data DIR (or data = \"...\" in the grid file)")
        if self.protocol not in protocols.PROTOCOLS:
            raise ConfigError(f"unknown protocol {self.protocol!r}; use one of {protocols.PROTOCOLS}")
        for name in ("models", "variants", "thresholds", "target_trials", "seeds"):
            if not getattr(self, name):
                raise ConfigError(f"{name} is empty; give at least one value")
        bad = [t for t in self.thresholds if str(t).lower() not in THRESHOLDS]
        if bad:
            raise ConfigError(f"unknown threshold(s) {bad}; use q1, mean, q3")
        try:
            self.target_trials = [int(k) for k in self.target_trials]
            self.seeds = [int(s) for s in self.seeds]
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"target trials and seeds must be integers ({exc})") from exc
        if any(k < 0 for k in self.target_trials):
            raise ConfigError(f"target trials must be >= 0, got {self.target_trials}")
        if self.gap_s is not None and self.gap_s < self.window_s:
            raise ConfigError(f"gap {self.gap_s} s is shorter than one window ({self.window_s} s): a test "
                              f"window would overlap training samples; use --gap {self.window_s} or more")
        if not 0 < self.calib_fraction < 1:
            raise ConfigError(f"calib_fraction must be between 0 and 1 (e.g. 0.3), got {self.calib_fraction}")
        if self.epochs is not None and int(self.epochs) < 1:
            raise ConfigError(f"epochs must be >= 1, got {self.epochs}")

        axes = {"models", "variants", "thresholds", "target_trials", "seeds", "subjects", "epochs", "train"}
        for i, part in enumerate(self.part):
            bad = sorted(set(part) - axes)
            if bad:
                raise ConfigError(f"grid part {i + 1}: key(s) {bad} cannot vary between parts; "
                                  f"a part may set {sorted(axes)}")
            replace(self, part=[], **part).validate()
        for m in self.models:
            resolve(m)  # an unknown model fails now, not in every unit
            for v in self.variants:
                normalise_variant(m, v)
        return self


def load_toml(path) -> dict:
    """The `[grid]` table of a TOML file, checked for unknown keys."""
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"grid file {p} not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"grid file {p}: {exc}") from None
    grid = doc.get("grid", doc)
    known = {f.name for f in fields(GridSpec)}
    unknown = sorted(set(grid) - known)
    if unknown:
        raise ConfigError(f"grid file {p}: unknown key(s) {unknown}; known keys: {sorted(known)}")
    if "data" in grid and not Path(grid["data"]).is_absolute():
        grid["data"] = str((p.parent / grid["data"]).resolve())
    return grid


def make_spec(toml_values: dict | None = None, **overrides) -> GridSpec:
    vals = dict(toml_values or {})
    vals.update({k: v for k, v in overrides.items() if v is not None})
    return GridSpec(**vals).validate()


def unit_hash(u: dict) -> str:
    canon = json.dumps({k: v for k, v in u.items() if k not in ("data", "threads")}, sort_keys=True,
                       separators=(",", ":"), default=str)
    return hashlib.sha256(canon.encode()).hexdigest()[:16]


def cell_key(u: dict) -> tuple:
    """The results.json cell a unit belongs to (all folds of one configuration)."""
    return (u["model"], u["variant"], u["target_trials"], u["threshold"], u["seed"])


def expand(spec: GridSpec, ds, fingerprint: str) -> list[dict]:
    """Every unit of the grid, in a stable order. The folds come from the protocol's splits, so a
    configuration that cannot be split (k too large, too few subjects) fails here, before any run.
    With parts, the union of the parts' units (each part = the base grid with its own axes)."""
    if spec.part:
        units, seen = [], set()
        for part in spec.part:
            for u in expand(replace(spec, part=[], **part), ds, fingerprint):
                if u["hash"] not in seen:
                    seen.add(u["hash"])
                    units.append(u)
        return units
    return _expand(spec, ds, fingerprint)


def _expand(spec: GridSpec, ds, fingerprint: str) -> list[dict]:

    wspec = WindowSpec(spec.window_s, spec.stride_s, spec.horizon_s)
    ks = spec.target_trials if spec.protocol in protocols.TARGET_TRIAL_PROTOCOLS else [0]
    folds_by_k = {}
    for k in ks:
        splits = protocols.make_splits(ds, spec.protocol, k=k, targets=spec.subjects,
                                       calib_fraction=spec.calib_fraction, folds=spec.folds, spec=wspec,
                                       gap_s=spec.gap_s)
        folds_by_k[k] = [(s.fold, s.target) for s in splits]
    units, seen = [], set()
    for model in spec.models:
        for variant in spec.variants:
            v = normalise_variant(model, variant)
            for thr in spec.thresholds:
                t = str(thr).lower() if uses_mask(model, v) else "-"
                for k in ks:
                    for seed in spec.seeds:
                        for fold, target in folds_by_k[k]:
                            u = {"schema": UNIT_SCHEMA, "data": str(Path(spec.data).resolve()),
                                 "format": spec.format, "fingerprint": fingerprint,
                                 "protocol": spec.protocol, "calib_fraction": spec.calib_fraction,
                                 "gap_s": spec.gap_s, "folds": spec.folds, "window_s": spec.window_s,
                                 "stride_s": spec.stride_s, "horizon_s": spec.horizon_s,
                                 "model": model, "variant": v, "threshold": t, "target_trials": k,
                                 "seed": seed, "epochs": spec.epochs, "train": dict(spec.train),
                                 "fold": fold, "target": target}
                            if spec.data_options:   # only when given: earlier units keep their hashes
                                u["data_options"] = dict(spec.data_options)
                            h = unit_hash(u)
                            if h not in seen:  # collapsed axes give the same unit twice
                                seen.add(h)
                                u["hash"] = h
                                units.append(u)
    return units


def fingerprint(ds) -> str:
    """A content hash of the dataset (keys, rates, shapes and every sample): results are only reused
    for the same data."""
    h = hashlib.sha256()
    for r in ds:
        h.update(f"{r.key}|{r.emg_fs}|{r.angle_fs}|{r.emg.shape}|{r.channels}|{r.speed_kmh}".encode())
        h.update(np.ascontiguousarray(r.emg).tobytes())
        h.update(np.ascontiguousarray(r.angle).tobytes())
    return h.hexdigest()[:16]


def spec_dict(spec: GridSpec) -> dict:
    return asdict(spec)
