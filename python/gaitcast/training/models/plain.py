"""The straightforward nn.Conv2d version of Table I: the reference the fast layers are checked against.

Not used for training. It exists so that `gaitcast bench train` can measure the speed-up honestly and
the tests can prove the fast layers compute the same numbers (`copy_into_fast`). Layout follows
Banville/Chambon: the window is a one-plane image (B, 1, C, L); the spatial conv's C output maps are
moved to the height axis; temporal convs have kernels (1, k).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from gaitcast.training.models.decoder import fit_length
from gaitcast.training.models.encoder import FILTERS, KERNELS, POOL, SLOPE, encoder_lengths
from gaitcast.training.models.layers import mlp


class PlainEncoder(nn.Module):
    def __init__(self, channels: int, length: int):
        super().__init__()
        self.channels, (self.t1, self.t2) = channels, encoder_lengths(length)
        self.spatial = nn.Conv2d(1, channels, (channels, 1))
        self.conv1 = nn.Conv2d(1, FILTERS, (1, KERNELS[0]))
        self.bn1 = nn.BatchNorm2d(FILTERS)
        self.conv2 = nn.Conv2d(FILTERS, FILTERS, (1, KERNELS[1]))
        self.bn2 = nn.BatchNorm2d(FILTERS)

    def forward(self, x):  # (B, C, L) -> (B, 16, C, T2)
        h = self.spatial(x.unsqueeze(1)).permute(0, 2, 1, 3)                  # (B, 1, C, L)
        h = self.bn1(F.leaky_relu(F.max_pool2d(self.conv1(h), (1, POOL)), SLOPE))  # (B, 16, C, T1)
        return self.bn2(F.leaky_relu(F.max_pool2d(self.conv2(h), (1, POOL)), SLOPE))  # (B, 16, C, T2)


class PlainDecoder(nn.Module):
    def __init__(self, channels: int, length: int):
        super().__init__()
        self.length = length
        self.up = nn.Upsample(scale_factor=(1, POOL), mode="nearest")
        self.convt1 = nn.ConvTranspose2d(FILTERS, FILTERS, (1, KERNELS[1]))
        self.bn1 = nn.BatchNorm2d(FILTERS)
        self.convt2 = nn.ConvTranspose2d(FILTERS, 1, (1, KERNELS[0]))
        self.spatial = nn.ConvTranspose2d(channels, 1, (channels, 1))

    def forward(self, h):  # (B, 16, C, T2) -> (B, C, L)
        z = self.bn1(F.leaky_relu(self.convt1(self.up(h)), SLOPE))   # (B, 16, C, 5*T2+4)
        z = fit_length(self.convt2(self.up(z)).squeeze(1), self.length)  # (B, C, L)
        return torch.sigmoid(self.spatial(z.unsqueeze(2)).squeeze(1))  # (B, C, L)


class PlainGaitModel(nn.Module):
    """Encoder + pattern head + amplitude head + activation decoder (the full A+B model)."""

    def __init__(self, channels: int, length: int):
        super().__init__()
        self.encoder = PlainEncoder(channels, length)
        n = FILTERS * channels * self.encoder.t2
        self.pattern_head = mlp(n, (500, 50), 1)
        self.amplitude_head = mlp(n, (500, 50), 2)
        self.decoder = PlainDecoder(channels, length)

    def forward(self, x):
        h = self.encoder(x)
        f = h.flatten(1)
        return {"pattern": self.pattern_head(f), "amplitude": self.amplitude_head(f),
                "mask": self.decoder(h)}


@torch.no_grad()
def copy_into_fast(plain: PlainGaitModel, fast) -> None:
    """Load the plain model's parameters into a fast `GaitModel` (decouple + activation decoder)."""
    pe, fe = plain.encoder, fast.encoder
    C, T2 = pe.channels, pe.t2
    fe.spatial.weight.copy_(pe.spatial.weight[:, 0, :, 0])
    fe.spatial.bias.copy_(pe.spatial.bias)
    for src, dst in ((pe.conv1, fe.block1), (pe.conv2, fe.block2)):
        dst.weight.copy_(src.weight[:, :, 0, :])
        dst.bias.copy_(src.bias)
    for src, dst in ((pe.bn1, fe.bn1), (pe.bn2, fe.bn2), (plain.decoder.bn1, fast.decoder.bn1)):
        dst.load_state_dict(src.state_dict())
    # plain flattens (filter, channel, time); fast flattens (channel, time, filter)
    perm = torch.arange(FILTERS * C * T2).view(FILTERS, C, T2).permute(1, 2, 0).reshape(-1)
    for src, dst in ((plain.pattern_head, fast.pattern_head), (plain.amplitude_head, fast.amplitude_head)):
        dst.load_state_dict(src.state_dict())
        dst[0].weight.copy_(src[0].weight[:, perm])
    pd, fd = plain.decoder, fast.decoder
    for src, dst in ((pd.convt1, fd.up1), (pd.convt2, fd.up2)):
        dst.weight.copy_(src.weight[:, :, 0, :])
        dst.bias.copy_(src.bias)
    fd.spatial.weight.copy_(pd.spatial.weight[:, 0, :, 0].T)
    fd.spatial.bias.fill_(float(pd.spatial.bias[0]))


def fast_features_to_plain(f, channels: int, t2: int):
    """(B, C*T2*16) fast features -> (B, 16, C, T2) plain layout (for comparisons)."""
    return f.view(-1, channels, t2, FILTERS).permute(0, 3, 1, 2)
