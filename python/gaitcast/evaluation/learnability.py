"""A check that a dataset is learnable: the grid's ridge baseline (evaluation.ridge, the one ridge
model) fitted on one recording and scored on another. Used by the synthetic-data test and
`gaitcast bench data`; a model worth its name must beat it."""
from __future__ import annotations

import numpy as np

from gaitcast.evaluation.models import FitTask
from gaitcast.evaluation.ridge import fit_ridge, labelled_windows, spec_of


def ridge_r2(train, test) -> tuple[float, float]:
    """(R², RMSE in degrees) on `test` of the ridge model fitted on `train` (two Recordings)."""
    fitted = fit_ridge(FitTask(train=[train], calib=[], config={}, target_mask=None, mask_source=None))
    starts, y = labelled_windows(test, spec_of({}))
    err = fitted.predict(test, starts)["angle"] - y
    return float(1 - np.mean(err ** 2) / np.var(y)), float(np.sqrt(np.mean(err ** 2)))
