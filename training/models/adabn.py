"""AdaBN baseline (Li et al. 2018): the spatio-temporal CNN with its batch-norm statistics
re-estimated on the target subject's (unlabelled) calibration windows instead of fine-tuning.

Same network and shapes as `stcnn.SpatioTemporalCNN`; step 3 calls `adapt_batchnorm`.
"""
from __future__ import annotations

import torch
import torch.nn as nn

from gaitcast.training.models.stcnn import SpatioTemporalCNN


class AdaBNBaseline(SpatioTemporalCNN):
    pass


@torch.no_grad()
def adapt_batchnorm(model: nn.Module, batches) -> int:
    """Replace every BatchNorm's running mean/var by the cumulative statistics of `batches` (an
    iterable of (B, C, L) tensors). Weights are untouched. Returns the number of windows seen."""
    bns = [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]
    saved = [(m.momentum, m.training) for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over all batches
    was = model.training
    model.eval()
    for m in bns:
        m.train()
    seen = 0
    try:
        for x in batches:
            model(x)
            seen += int(x.shape[0])
    finally:
        for m, (mom, tr) in zip(bns, saved):
            m.momentum = mom
        model.train(was)
    return seen
