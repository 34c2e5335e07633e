"""AdaBN baseline (Li et al. 2018): the spatio-temporal CNN with its batch-norm statistics
replaced by the target subject's, computed on the target's (unlabelled) calibration windows,
instead of fine-tuning.

Same network and shapes as `stcnn.SpatioTemporalCNN`. AdaBN presupposes a source model whose BN
statistics *are* the source data's: with few optimizer steps, running averages (momentum 0.1) are
still mostly their initial values, and the eval-mode network is not the one the weights were trained
for. So step 2 of `adabn` sets exact source statistics (`adapt_batchnorm` on the training windows)
before every validation, and step 3 sets the target's (docs/model.md, "AdaBN").
"""
from __future__ import annotations

import torch
import torch.nn as nn

from gaitcast.training.models.stcnn import SpatioTemporalCNN
from gaitcast.training.models.layers import ChannelsLastBN


class AdaBNBaseline(SpatioTemporalCNN):
    pass


class _Stop(Exception):
    """Raised by a hook once the layer being adapted has seen its input (skips the rest)."""


def _rows(bn: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """The (rows, features) matrix a batch norm takes its statistics over."""
    f = bn.num_features
    if isinstance(bn, ChannelsLastBN):
        return x.reshape(-1, f)
    return x.reshape(-1, f) if x.dim() == 2 else x.movedim(1, -1).reshape(-1, f)


def batchnorm_layers(model: nn.Module) -> list:
    return [m for m in model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


@torch.no_grad()
def adapt_batchnorm(model: nn.Module, batches) -> int:
    """Set every batch norm's running mean/var to the mean/(population) variance of that layer's
    input over *all* of `batches`, layer by layer in forward order, with the layers before it
    already adapted: each layer's statistics are exactly those of the data under the adapted
    network (Li et al.'s AdaBN). Weights are untouched; the model ends in eval mode.

    `batches`: a sequence of (B, C, L) tensors, or a callable returning a fresh iterable of them
    (it is iterated once per layer). Returns the number of windows seen."""
    get = batches if callable(batches) else (lambda: batches)
    bns = batchnorm_layers(model)
    model.eval()
    if not bns:
        return sum(int(x.shape[0]) for x in get())
    order: list = []

    def note(m, inp):
        if not any(m is o for o in order):
            order.append(m)
    hooks = [m.register_forward_pre_hook(note) for m in bns]
    try:
        first = next(iter(get()), None)
        if first is None:
            raise ValueError("adapt_batchnorm: no windows to take batch-norm statistics from")
        model(first)
    finally:
        for h in hooks:
            h.remove()
    seen = 0
    for bn in order:
        acc = {"n": 0, "mean": None, "m2": None}

        def collect(m, inp, acc=acc):
            r = _rows(m, inp[0]).double()
            n, mean = r.shape[0], r.mean(0)
            m2 = ((r - mean) ** 2).sum(0)
            if acc["n"] == 0:
                acc.update(n=n, mean=mean, m2=m2)
            else:  # Chan et al.'s pairwise update: exact, and stable in float64
                tot = acc["n"] + n
                d = mean - acc["mean"]
                acc["mean"] = acc["mean"] + d * (n / tot)
                acc["m2"] = acc["m2"] + m2 + d * d * (acc["n"] * n / tot)
                acc["n"] = tot
            raise _Stop
        h = bn.register_forward_pre_hook(collect)
        seen, nb = 0, 0
        try:
            for x in get():
                try:
                    model(x)
                except _Stop:
                    pass
                seen += int(x.shape[0])
                nb += 1
        finally:
            h.remove()
        bn.running_mean.copy_(acc["mean"].to(bn.running_mean.dtype))
        bn.running_var.copy_((acc["m2"] / acc["n"]).to(bn.running_var.dtype))
        if bn.num_batches_tracked is not None:
            bn.num_batches_tracked.fill_(nb)
    return seen
