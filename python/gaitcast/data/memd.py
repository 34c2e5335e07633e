"""Multivariate empirical mode decomposition (MEMD, Rehman & Mandic 2010), numpy/scipy only.

An n-channel signal x (T, n) is split into IMFs (intrinsic mode functions) that share their scales
across channels, plus a residue: x = sum(imfs) + residue, exactly.

Sifting (one IMF): project the signal onto K directions on the unit hypersphere S^(n-1); for each
direction, find the projection's maxima and minima and interpolate the *multivariate* signal at those
instants with a cubic spline (the direction's upper and lower envelope curves, each (T, n)); the
local mean is the average of the K upper envelopes (Rehman & Mandic's eq. 8); subtract it, repeat.

Directions: a Hammersley set in [0, 1)^n (first coordinate (i + 1/2)/K, the others radical inverses
in bases 2, 3, 5, ...) sent through the inverse normal CDF and normalised. A normalised standard
normal vector is uniform on the sphere, so the low-discrepancy cube points become well-spread,
deterministic directions (Rehman & Mandic map Hammersley points through hyperspherical angles
instead; both cover the sphere evenly). For n = 1 and K = 2 the directions are -1 and +1 and MEMD is
classic EMD (upper and lower envelope, mean of the two).

Stopping rule for the sifting (Rilling, Flandrin & Goncalves 2003, as in Rehman & Mandic's code):
per direction k, m_k(t) and a_k(t) are the mid-line and half the distance of the upper and lower
envelope of the projection; the evaluation function is sigma(t) = mean_k |m_k(t)| / mean_k a_k(t)
(Rehman & Mandic use the norms of the multivariate mean and envelope distance; the projections'
give the same ratio for evenly spread directions and keep the cost linear). Stop when sigma < sd (0.075)
on all but a fraction tol (0.075) of the samples and sigma < sd2 (0.75) everywhere, or after
`max_sifts` (default 10, the fixed sift number of Wu & Huang's ensemble EMD, 2009: noisy
rectified EMG seldom meets Rilling's thresholds, and more sifts only flatten the IMFs' amplitude). Decomposition stops when every projection of the residue has fewer than 3 extrema
(a trend), or after `max_imfs`.

Envelopes are natural cubic splines (all directions solved as one banded system). Ends: extrema are
mirrored about the first and last sample (two each side) before interpolating, so the splines do not
swing freely at the edges.

Noise assistance (NA-MEMD, Rehman, Park, Huang & Mandic 2013): `noise_channels` extra channels of
white noise (std = `noise_ratio` x the signal channels' mean std) are decomposed with the signal and
dropped afterwards. Their quasi-dyadic filter-bank behaviour aligns the signal's IMFs to fixed
scales and reduces mode mixing; the signal's decomposition stays exact (the noise lives only in
its own channels).

`memd_mask` turns the low-frequency IMFs of a recording's rectified EMG into a (bins, C) mask averaged
per gait cycle like the double-threshold masks (docs/model.md, "MEMD masks").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcast.data.labels import gait_labels
from gaitcast.data.masks import cycle_bins, rectified as rectify
from gaitcast.errors import ConfigError, DataError

_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97)


def radical_inverse(i: np.ndarray, base: int) -> np.ndarray:
    """Van der Corput radical inverse of the integers `i` in `base` (values in [0, 1))."""
    i = np.asarray(i, np.int64).copy()
    out = np.zeros(i.shape, np.float64)
    f = 1.0 / base
    while np.any(i > 0):
        out += f * (i % base)
        i //= base
        f /= base
    return out


def hammersley(k: int, dim: int) -> np.ndarray:
    """(k, dim) Hammersley points in (0, 1)^dim (radical inverses of 1..k, so no coordinate is 0)."""
    if dim > len(_PRIMES) + 1:
        raise ConfigError(f"Hammersley directions support up to {len(_PRIMES) + 1} dimensions, got {dim}")
    i = np.arange(k)
    cols = [(i + 0.5) / k] + [radical_inverse(i + 1, p) for p in _PRIMES[: dim - 1]]
    return np.stack(cols, axis=1)


def sphere_directions(k: int, n: int) -> np.ndarray:
    """(k, n) unit vectors, evenly spread over the sphere S^(n-1) (see the module docstring)."""
    from scipy.special import ndtri  # deferred: scipy (MEMD only; the runtime needs no scipy)

    if n < 1 or k < 2:
        raise ConfigError(f"need n >= 1 channels and k >= 2 directions, got n={n}, k={k}")
    g = ndtri(np.clip(hammersley(k, n), 1e-12, 1 - 1e-12))
    nrm = np.linalg.norm(g, axis=1, keepdims=True)
    return g / np.where(nrm > 0, nrm, 1.0)


@dataclass
class MemdResult:
    imfs: np.ndarray          # (M, T, n) high to low frequency
    residue: np.ndarray       # (T, n)
    sifts: list               # sifting iterations per IMF

    def components(self) -> np.ndarray:
        """(M + 1, T, n): the IMFs followed by the residue."""
        return np.concatenate([self.imfs, self.residue[None]], axis=0)


def _extrema(p: np.ndarray):
    """Per column of p (T, K): indices of local maxima and minima (plateaus count once, at their start)."""
    d = np.diff(p, axis=0)
    maxi = (d[:-1] > 0) & (d[1:] <= 0)
    mini = (d[:-1] < 0) & (d[1:] >= 0)
    return maxi, mini


def _mirrored(idx: np.ndarray, t_end: int, nsym: int = 2):
    """Knot instants: the extrema `idx` plus `nsym` mirrored about each end (and the end sample
    itself when nothing lands beyond it), and the sample each knot takes its value from."""
    left = -idx[:nsym][::-1]
    right = 2 * t_end - idx[-nsym:][::-1]
    left, right = left[left < 0], right[right > t_end]
    tt = [left, idx, right]
    src = [-left, idx, 2 * t_end - right]
    if left.size == 0:
        tt.insert(0, np.array([0]))
        src.insert(0, np.array([0]))
    if right.size == 0:
        tt.append(np.array([t_end]))
        src.append(np.array([t_end]))
    tt, src = np.concatenate(tt), np.concatenate(src)
    keep = np.concatenate([[True], np.diff(tt) > 0])
    return tt[keep].astype(np.float64), src[keep]


def _envelope_sum(knots: list, h: np.ndarray, dirs: np.ndarray, t_end: int):
    """Sum over blocks of natural cubic splines through h[src] at the knot instants (one block per
    entry of `knots`, (tt, src) pairs, block b belonging to direction dirs[b]), evaluated at
    0..t_end: (sum of the multivariate envelopes (T, n), each block's envelope of its projection
    (K, T)).

    All blocks are solved as one banded (tridiagonal, block-diagonal) system, and since a spline is
    linear in its knot values and second derivatives, the sum over blocks is one sparse (T, 2N)
    matrix product: no (K, T, n) array of single envelopes is ever formed."""
    from scipy.linalg import solve_banded  # deferred: scipy (MEMD only; the runtime needs no scipy)
    from scipy.sparse import csr_matrix  # deferred: scipy (MEMD only; the runtime needs no scipy)

    sizes = np.array([k[0].size for k in knots])
    off = np.concatenate([[0], np.cumsum(sizes)])
    x = np.concatenate([k[0] for k in knots])
    blk = np.repeat(np.arange(len(knots)), sizes)
    y = h[np.concatenate([k[1] for k in knots])]                 # (N, n)
    y = np.concatenate([y, np.einsum("ij,ij->i", y, dirs[blk])[:, None]], axis=1)   # + projection
    N = x.size
    first = np.zeros(N, bool)
    first[off[:-1]] = True
    last = np.zeros(N, bool)
    last[off[1:] - 1] = True
    interior = ~(first | last)
    dx = np.diff(x)
    hl = np.ones(N)
    hr = np.ones(N)
    hl[1:] = dx
    hr[:-1] = dx
    ab = np.zeros((3, N))
    ab[1] = np.where(interior, 2.0 * (hl + hr), 1.0)
    ab[0, 1:] = np.where(interior, hr, 0.0)[:-1]                  # coefficient of M[i+1] in row i
    ab[2, :-1] = np.where(interior, hl, 0.0)[1:]                  # coefficient of M[i-1] in row i
    sl = np.zeros_like(y)
    sl[:-1] = np.diff(y, axis=0) / np.where(dx > 0, dx, 1.0)[:, None]
    rhs = np.zeros_like(y)
    ii = np.flatnonzero(interior)
    rhs[ii] = 6.0 * (sl[ii] - sl[ii - 1])
    M = solve_banded((1, 1), ab, rhs)
    # interval of every (block, t): knot instants are integers, so "last knot at or before t" is a
    # cumulative maximum over a marker array; knots mirrored before t = 0 start each row
    K, Tn = len(knots), t_end + 1
    mark = np.full((K, Tn), -1, np.int64)
    inside = (x >= 0) & (x <= t_end)
    mark[blk[inside], x[inside].astype(np.int64)] = np.flatnonzero(inside)
    j = np.maximum.accumulate(mark, axis=1)
    j0 = off[:-1] + np.array([int(np.searchsorted(k[0], 0.0, side="right")) - 1 for k in knots])
    j = np.where(j < 0, j0[:, None], j)
    j = np.minimum(j, (off[1:] - 2)[:, None]).reshape(-1)        # the last interval of each block
    tt = np.tile(np.arange(Tn, dtype=np.float64), K)
    hh = x[j + 1] - x[j]
    A = (x[j + 1] - tt) / hh
    B = 1.0 - A
    cA = (A ** 3 - A) * (hh * hh / 6.0)
    cB = (B ** 3 - B) * (hh * hh / 6.0)
    rows = np.tile(np.arange(Tn), 4 * K)
    cols = np.concatenate([j, j + 1, N + j, N + j + 1])
    W = csr_matrix((np.concatenate([A, B, cA, cB]), (rows, cols)), shape=(Tn, 2 * N))
    out = W @ np.concatenate([y[:, :-1], M[:, :-1]], axis=0)
    q, Mq = y[:, -1], M[:, -1]
    proj = (A * q[j] + B * q[j + 1] + cA * Mq[j] + cB * Mq[j + 1]).reshape(K, Tn)
    return out, proj


def _mean_and_amplitude(h: np.ndarray, dirs: np.ndarray):
    """Local mean (T, n), the evaluation function sigma (T,) of the stopping rule, extrema counts
    per direction (K,). The mean is the average over directions of the mid-line of the upper and lower
    multivariate envelope; sigma = mean_k |m_k| / mean_k a_k with m_k, a_k the mid-line and half the
    distance of the envelopes of the projection on direction k (Rilling's |m| / a, per direction)."""
    T = h.shape[0]
    p = h @ dirs.T
    maxi, mini = _extrema(p)
    counts = maxi.sum(axis=0) + mini.sum(axis=0)
    ups, los, used = [], [], []
    for k in range(dirs.shape[0]):
        imax = np.flatnonzero(maxi[:, k]) + 1
        imin = np.flatnonzero(mini[:, k]) + 1
        if imax.size < 2 or imin.size < 2:
            continue
        ups.append(_mirrored(imax, T - 1))
        los.append(_mirrored(imin, T - 1))
        used.append(k)
    if not ups:
        return None, None, counts
    d = dirs[used]
    su, pu = _envelope_sum(ups, h, d, T - 1)
    sl, pl = _envelope_sum(los, h, d, T - 1)
    K = len(used)
    a = np.abs(pu - pl).mean(axis=0) / 2
    m = np.abs(pu + pl).mean(axis=0) / 2
    return 0.5 * (su + sl) / K, m / np.maximum(a, 1e-12 * (np.abs(h).max() + 1e-300)), counts


def memd(x, directions: int | None = None, max_imfs: int | None = None, max_sifts: int = 10,
         sd: float = 0.075, sd2: float = 0.75, tol: float = 0.075, noise_channels: int = 0,
         noise_ratio: float = 0.1, seed: int = 0, stop_below: float | None = None) -> MemdResult:
    """MEMD of x (T, n) (a 1-D x is one channel). `directions`: K (default max(16, 4n) over the
    signal plus noise channels). `stop_below`: stop after the first IMF whose mean frequency (in
    cycles per sample) is below this (what is left is the residue): the slowest IMFs cost the most
    sifts and a mask needs none below the gait scale. See the module docstring for the rest."""
    x = np.asarray(x, np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 8:
        raise DataError(f"MEMD needs an (T, n) signal with T >= 8 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise DataError("MEMD input holds NaN or infinite samples; fill or cut them first")
    T, n = x.shape
    if noise_channels:
        scale = noise_ratio * float(np.mean(x.std(axis=0))) or noise_ratio
        noise = np.random.default_rng(seed).standard_normal((T, noise_channels)) * scale
        x_all = np.concatenate([x, noise], axis=1)
    else:
        x_all = x
    dim = x_all.shape[1]
    K = int(directions or max(16, 4 * dim))
    dirs = sphere_directions(K, dim)
    max_imfs = int(max_imfs or max(1, int(np.log2(T))))
    r = x_all.copy()
    imfs, sifts = [], []
    while len(imfs) < max_imfs:
        counts = _extrema(r @ dirs.T)
        if np.all(counts[0].sum(axis=0) + counts[1].sum(axis=0) < 3):
            break
        h = r.copy()
        it = 0
        while it < max_sifts:
            m, sigma, _ = _mean_and_amplitude(h, dirs)
            if m is None:
                break
            it += 1
            h = h - m
            if np.mean(sigma > sd) <= tol and not np.any(sigma > sd2):
                break
        if it == 0:
            break
        imfs.append(h)
        sifts.append(it)
        r = r - h
        if stop_below is not None and mean_frequency(h[:, :n], 1.0) < stop_below:
            break
    arr = np.stack(imfs)[:, :, :n] if imfs else np.zeros((0, T, n))
    return MemdResult(arr, r[:, :n], sifts)


def mean_frequency(imf: np.ndarray, fs: float) -> float:
    """Zero-crossing estimate of an IMF's mean frequency (Hz), averaged over channels."""
    imf = np.asarray(imf)
    if imf.ndim == 1:
        imf = imf[:, None]
    zc = np.sum(np.diff(np.signbit(imf), axis=0), axis=0)
    return float(np.mean(zc) * fs / (2.0 * imf.shape[0]))


# ---- masks --------------------------------------------------------------------------------------

MASK_FS = 25.0  # Hz: the rectified EMG is low-passed and resampled to this rate before MEMD


def envelope_signal(rectified: np.ndarray, fs: float, target_fs: float = MASK_FS):
    """The rectified EMG (n, C) low-passed and resampled to ~target_fs (polyphase, anti-aliased):
    the activation content is far below 12 Hz, and MEMD's cost grows with the length."""
    from scipy.signal import resample_poly  # deferred: scipy (MEMD only; the runtime needs no scipy)

    r = np.asarray(rectified, np.float64)
    down = max(1, int(round(fs / target_fs)))
    return (resample_poly(r, 1, down, axis=0) if down > 1 else r), fs / down, down


def pick_imf(res: MemdResult, which: str | int = "stride", fs: float = 1.0,
             stride_hz: float | None = None) -> tuple[np.ndarray, int]:
    """One component (T, n) of a decomposition and its index into IMFs + residue: an index,
    'antepenultimate' (third from last of IMF_1..IMF_M, residue: the paper's choice) or 'stride' (the
    IMF whose mean frequency is nearest, on a log scale, to the stride frequency `stride_hz`)."""
    comps = res.components()
    if which == "stride":
        if not stride_hz or res.imfs.shape[0] == 0:
            raise DataError("the 'stride' IMF needs the stride frequency and at least one IMF")
        f = np.array([mean_frequency(c, fs) for c in res.imfs])
        i = int(np.argmin(np.abs(np.log(np.maximum(f, 1e-9) / stride_hz))))
        return comps[i], i
    i = {"antepenultimate": -3, "penultimate": -2}.get(which, which) if isinstance(which, str) else int(which)
    if not isinstance(i, int):
        raise ConfigError(f"IMF choice {which!r}: use an index, 'stride', 'antepenultimate' or 'penultimate'")
    if not -comps.shape[0] <= i < comps.shape[0]:
        raise DataError(f"the decomposition has {comps.shape[0]} components (IMFs + residue); "
                        f"component {which!r} does not exist (the signal is too short)")
    return comps[i], i % comps.shape[0]


def stride_frequency(cycles, fs: float) -> float:
    c = np.asarray(cycles, np.int64).reshape(-1, 2)
    if c.shape[0] == 0:
        raise DataError("no complete gait cycle: the stride frequency is undefined")
    return float(fs / np.median(c[:, 1] - c[:, 0]))


def memd_activation(rectified: np.ndarray, fs: float, cycles, which="stride", **memd_kw):
    """The chosen MEMD component of a recording's rectified EMG, back on the EMG timeline (n, C),
    with the decomposition (at the reduced rate `efs`) and the component's index."""
    env, efs, down = envelope_signal(rectified, fs)
    sf = stride_frequency(cycles, fs)
    kw = dict(memd_kw)
    if which == "stride":
        kw.setdefault("stop_below", 0.5 * sf / efs)   # nothing slower than half the stride frequency is needed
    res = memd(env, **kw)
    comp, idx = pick_imf(res, which, efs, sf)
    n = np.asarray(rectified).shape[0]
    t = np.arange(n) / fs
    te = np.arange(comp.shape[0]) / efs
    up = np.stack([np.interp(t, te, comp[:, c]) for c in range(comp.shape[1])], axis=1)
    return up, res, efs, idx


def scale_unit(per_cycle_mean: np.ndarray) -> np.ndarray:
    """Per channel: (m - min) / (max - min) over the phase bins, so the mask is in [0, 1] like the
    DT mask (an IMF is a zero-mean oscillation; only its shape over the cycle matters)."""
    m = np.asarray(per_cycle_mean, np.float64)
    lo, hi = m.min(axis=0), m.max(axis=0)
    return (m - lo) / np.where(hi - lo > 0, hi - lo, 1.0)


def memd_cycle_bins(rectified, fs: float, cycles, bins: int = 100, which="stride", **memd_kw):
    """(K, bins, C) per-cycle phase-binned MEMD component (unscaled), for pooling over recordings."""

    comp = memd_activation(rectified, fs, cycles, which, **memd_kw)[0]
    return cycle_bins(comp, cycles, bins)


def mask_from_cycle_bins(parts) -> np.ndarray:
    """The (bins, C) MEMD mask from pooled per-cycle bins: averaged per gait cycle, scaled to [0, 1]."""
    per = np.concatenate(list(parts))
    if per.shape[0] == 0:
        raise DataError("no complete gait cycle to build a MEMD mask from")
    return scale_unit(np.nanmean(per, axis=0))


def subject_memd_mask(recordings, bins: int = 100, which="stride", design=None, **memd_kw) -> np.ndarray:
    """The MEMD mask (bins, C) of one subject from all its recordings (cycles pooled), as
    masks.subject_mask does for the double-threshold mask."""

    parts = []
    for rec in recordings:
        lab = gait_labels(rec)
        parts.append(memd_cycle_bins(rectify(rec, design), rec.emg_fs, lab.cycles, bins, which, **memd_kw))
    return mask_from_cycle_bins(parts)
