"""Training configuration: defaults.toml + an optional user TOML file + command-line overrides.

Unknown tables or keys are errors that name the key and the valid ones (a typo must not silently
train with a default). Values keep the type of their default (int stays int, lists stay lists).
"""
from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

from gaitcast.data.windows import WindowSpec
from gaitcast.errors import ConfigError
from gaitcast.training.models import MODELS, Variant

DEFAULTS_PATH = Path(__file__).with_name("defaults.toml")


def defaults() -> dict:
    with open(DEFAULTS_PATH, "rb") as fh:
        return tomllib.load(fh)


def _coerce(key: str, value, default):
    if isinstance(default, bool):
        if isinstance(value, str):
            low = value.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ConfigError(f"config {key}: expected true/false, got {value!r}")
        return bool(value)
    try:
        if isinstance(default, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(default, float):
            return float(value)
        if isinstance(default, list):
            if isinstance(value, str):
                value = json.loads(value) if value.strip().startswith("[") else [v for v in value.split(",")]
            item = default[0] if default else None
            return [_coerce(key, v, item) if item is not None else v for v in value]
        if isinstance(default, str):
            return str(value)
    except (TypeError, ValueError, json.JSONDecodeError):
        raise ConfigError(f"config {key}: expected {type(default).__name__}, got {value!r}") from None
    return value


def merge(base: dict, update: dict, where: str = "") -> dict:
    """`base` with `update` applied; every key of `update` must exist in `base`."""
    out = copy.deepcopy(base)
    for table, values in update.items():
        if table not in out:
            raise ConfigError(f"config{where}: unknown table [{table}]; valid tables: {', '.join(sorted(out))}")
        if not isinstance(values, dict):
            raise ConfigError(f"config{where}: [{table}] must be a table of keys")
        for key, value in values.items():
            if key not in out[table]:
                raise ConfigError(f"config{where}: unknown key {table}.{key}; valid keys in [{table}]: "
                                  f"{', '.join(sorted(out[table]))}")
            out[table][key] = _coerce(f"{table}.{key}", value, out[table][key])
    return out


def parse_set(items) -> dict:
    """['optim.lr=0.001', 'main.epochs=3'] -> {'optim': {'lr': '0.001'}, 'main': {'epochs': '3'}}."""
    out: dict = {}
    for item in items or ():
        key, sep, value = str(item).partition("=")
        table, dot, name = key.strip().partition(".")
        if not sep or not dot or not name:
            raise ConfigError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. --set main.epochs=5")
        out.setdefault(table, {})[name] = value.strip()
    return out


def load_config(path=None, overrides: dict | None = None) -> dict:
    """Resolved config: defaults, then the TOML file at `path`, then `overrides` (nested dict)."""
    cfg = defaults()
    if path:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config file {p} not found")
        try:
            with open(p, "rb") as fh:
                user = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"config file {p} is not valid TOML: {exc}") from None
        cfg = merge(cfg, user, f" file {p}")
    if overrides:
        cfg = merge(cfg, overrides)
    validate(cfg)
    return cfg


def validate(cfg: dict) -> None:
    if cfg["model"]["name"].lower() not in MODELS + ("baseline",):
        raise ConfigError(f"unknown model {cfg['model']['name']!r} (model.name); choose one of {', '.join(MODELS)}")
    Variant.parse(cfg["model"]["variant"])
    if cfg["data"]["threshold"].lower() not in ("q1", "q2", "mean", "q3"):
        raise ConfigError(f"data.threshold {cfg['data']['threshold']!r}: use q1, mean or q3")
    if not 0 <= cfg["data"]["val_fraction"] < 0.9:
        raise ConfigError(f"data.val_fraction must be in [0, 0.9), got {cfg['data']['val_fraction']}")
    if cfg["optim"]["batch_size"] < 2:
        raise ConfigError("optim.batch_size must be >= 2 (batch norm needs two windows)")
    if cfg["optim"]["schedule"] not in ("restarts", "run"):
        raise ConfigError(f"optim.schedule {cfg['optim']['schedule']!r}: use \"restarts\" (cosine warm restarts "
                          "every optim.cosine_period epochs) or \"run\" (one cosine over each step's epochs)")
    if cfg["main"]["select"] not in ("loss", "angle"):
        raise ConfigError(f"main.select {cfg['main']['select']!r}: use \"loss\" (select on the training loss) "
                          "or \"angle\" (on the validation angle RMSE)")
    w = cfg["main"]["angle_weight"]
    if not (w >= 0 and w < float("inf")):
        raise ConfigError(f"main.angle_weight must be a finite number >= 0 (weight of L4 in variants with R), "
                          f"got {w}")
    for t in ("timing", "main", "finetune"):
        if cfg[t]["epochs"] < 0:
            raise ConfigError(f"{t}.epochs must be >= 0")
    mc = cfg["finetune"]["min_cycles"]
    if isinstance(mc, bool) or not isinstance(mc, int) or mc < 0:
        raise ConfigError(f"finetune.min_cycles must be a whole number >= 0 (complete gait cycles step 3 needs "
                          f"in the calibration part; 0 = fine-tune on the angle alone), got {mc!r}")


def to_toml(cfg: dict) -> str:
    """Serialise a resolved config (flat tables of scalars and lists) as TOML."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    lines = []
    for table, values in cfg.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {val(v)}" for k, v in values.items()]
        lines.append("")
    return "\n".join(lines)


def window_spec(cfg: dict) -> WindowSpec:
    """The run's window, stride and horizon (seconds) from its config."""
    d = cfg["data"]
    return WindowSpec(float(d["window_s"]), float(d["stride_s"]), float(d["horizon_s"]))


def model_name(cfg: dict) -> str:
    """The network a config names; "baseline" is the paper's ST-CNN (the one place this alias lives)."""
    n = cfg["model"]["name"].lower()
    return "stcnn" if n == "baseline" else n
