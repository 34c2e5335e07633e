"""Grid adapter of the Table VIII variants (model `oracle`, variants DT_I, DT_W, MEMD_I, MEMD_W).

Training is gaitcast.training.oracle's; this module only builds the unit's training config (the
proposed model's, variant A, with the grid's overrides and axes, as torch_models does) and hands over
the fold's recordings. MEMD decompositions are cached per recording content under EXP/cache/memd, so
a grid decomposes each recording once (a decomposition depends on that recording alone: no leakage).
"""
from __future__ import annotations

from gaitcast.errors import ConfigError


def fit(task):
    from gaitcast.evaluation.torch_models import training_config

    try:
        from gaitcast.training.oracle import train_oracle
    except ImportError as exc:
        raise ConfigError(f"the oracle variants need gaitcast.training ({exc}); install the train extra") from exc
    u = dict(task.config)
    cfg = training_config({**u, "model": "proposed", "variant": "A"})
    work = task.work_dir
    cache = work.parents[2] / "cache" / "memd" if work is not None and len(work.parents) > 2 else None
    return train_oracle(task.train, task.calib, cfg, u["variant"], out=work, log=task.log, cache=cache)
