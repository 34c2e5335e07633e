"""FLOPs of the proposed model counted from its Table I layer shapes (multiply-add = 2 FLOPs).

Counted: every conv / transposed conv / linear layer at its nominal size (the fast layers' polyphase
matrices contain structural zeros; those extra products are not counted: efficiency measures useful
work). Backward = 2 x forward per layer (input and weight gradients), except the first layer, whose
input needs no gradient (1 x). Batch norm, activations and pooling are left out (no multiply-adds
worth counting next to the matrix products).
"""
from __future__ import annotations

from gaitcast.training.models.encoder import FILTERS, KERNELS, POOL, encoder_lengths


def proposed_flops(channels: int, length: int, decoder: bool = True) -> dict:
    C, L = channels, length
    t1, t2 = encoder_lengths(L)
    n = C * t2 * FILTERS
    conv1_len, conv2_len = L - KERNELS[0] + 1, t1 - KERNELS[1] + 1
    layers = {
        "spatial": 2 * C * C * L,
        "conv1": 2 * FILTERS * 1 * KERNELS[0] * C * conv1_len,
        "conv2": 2 * FILTERS * FILTERS * KERNELS[1] * C * conv2_len,
        "pattern_head": 2 * (n * 500 + 500 * 50 + 50 * 1),
        "amplitude_head": 2 * (n * 500 + 500 * 50 + 50 * 2),
    }
    if decoder:
        up1_in = t2 * POOL                    # upsampled length into the first transposed conv
        up2_in = (up1_in + KERNELS[1] - 1) * POOL
        layers.update({
            "decoder_convt1": 2 * FILTERS * FILTERS * KERNELS[1] * C * up1_in,
            "decoder_convt2": 2 * FILTERS * 1 * KERNELS[0] * C * up2_in,
            "decoder_spatial": 2 * C * C * L,
        })
    fwd = sum(layers.values())
    bwd = 2 * fwd - layers["spatial"]  # no input gradient for the first layer
    return {"layers": layers, "forward": fwd, "backward": bwd, "train": fwd + bwd}
