"""Adapter from the grid's model interface to gaitcast.training (the paper's networks and baselines).

Training itself is gaitcast.training's code; this module only hands it the fold's training and
calibration recordings, the target's mask and the cell's config, and wraps its per-window predictor.
"""
from __future__ import annotations

from gaitcast.errors import ConfigError


def _api():
    try:
        from gaitcast.training import api
    except ImportError as exc:
        raise ConfigError(f"the torch models need gaitcast.training's Python API ({exc}); install the "
                          "train extra (pip install 'gaitcast[train]') or use --models ridge,mean") from exc
    return api


def fit(task):
    api = _api()
    return api.fit_for_evaluation(task)
