"""The causal sEMG preprocessing chain (C++ core, gaitcast._core.dsp) and its design.

Coefficients are designed here once, with scipy, as second-order sections; the C++ chain runs them.
A `ChainDesign` is plain data (`to_dict`/`from_dict`): a model bundle carries it, so a board without
scipy runs the identical chain from stored coefficients.

Chain, in order: band-pass (Butterworth) -> mains notch(es) -> full-wave rectification -> z-score
with statistics from a calibration recording. Non-finite input samples are replaced by the channel's
last finite value (0 before any) before they reach the filter state; the channel is flagged and
counted (`Preprocessor.repaired_counts`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from gaitcast import _core
from gaitcast.errors import ConfigError

SosCascade = _core.dsp.SosCascade


@dataclass(frozen=True)
class ChainDesign:
    """A designed filter chain: the SOS matrix and the parameters that produced it."""

    fs: float
    band: tuple[float, float]
    order: int
    notch_hz: float | None
    notch_q: float
    harmonics: int
    sos: np.ndarray = field(repr=False)
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {
            "fs": self.fs, "band_hz": list(self.band), "order": self.order,
            "notch_hz": self.notch_hz, "notch_q": self.notch_q, "harmonics": self.harmonics,
            "sos": np.asarray(self.sos, dtype=float).tolist(), "notes": list(self.notes),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ChainDesign":
        sos = np.asarray(d["sos"], dtype=np.float64)
        if sos.ndim != 2 or sos.shape[1] != 6:
            raise ConfigError(f"filter design: 'sos' must have shape (sections, 6), got {sos.shape}")
        return cls(float(d["fs"]), tuple(d["band_hz"]), int(d["order"]), d.get("notch_hz"),
                   float(d.get("notch_q", 30.0)), int(d.get("harmonics", 0)), sos,
                   tuple(d.get("notes", ())))


def design_chain(fs: float, band: tuple[float, float] = (20.0, 500.0), order: int = 8,
                 notch_hz: float | None = 50.0, notch_q: float = 30.0,
                 harmonics: int = 0) -> ChainDesign:
    """Design the band-pass + notch cascade.

    `order` is the band-pass filter's total order (8: four poles per edge, scipy `butter(4, band)`).
    Where the upper edge is not below 0.45·fs it is clamped there and the clamp is reported in
    `notes` (and as a warning): at 1000 Hz, 20–500 Hz becomes 20–450 Hz. `harmonics` adds notches at
    2·f, 3·f, … below Nyquist. `notch_hz=None` disables the notch (60 for 60 Hz mains).
    """
    from scipy import signal  # deferred: scipy (filter design only; a board runs stored coefficients)

    if fs <= 0 or not np.isfinite(fs):
        raise ConfigError(f"sampling rate must be a positive number of Hz, got {fs}")
    if order < 2 or order % 2:
        raise ConfigError(f"band-pass order must be an even number >= 2, got {order}")
    lo, hi = float(band[0]), float(band[1])
    notes = []
    if hi >= 0.45 * fs:
        new_hi = 0.45 * fs
        notes.append(f"upper band edge {hi:g} Hz clamped to {new_hi:g} Hz (0.45 x fs = {fs:g} Hz)")
        warnings.warn(notes[-1], stacklevel=2)
        hi = new_hi
    if not 0 < lo < hi:
        raise ConfigError(f"band edges must satisfy 0 < low < high < 0.45*fs, got {lo:g}-{hi:g} Hz at fs={fs:g}")
    sections = [signal.butter(order // 2, [lo, hi], btype="bandpass", fs=fs, output="sos")]
    if notch_hz is not None:
        if notch_hz <= 0:
            raise ConfigError(f"notch frequency must be positive (50 or 60 Hz), got {notch_hz}")
        for k in range(1, harmonics + 2):
            f0 = notch_hz * k
            if f0 >= fs / 2:
                notes.append(f"notch harmonic {f0:g} Hz skipped (not below Nyquist)")
                break
            b, a = signal.iirnotch(f0, notch_q, fs=fs)
            sections.append(signal.tf2sos(b, a))
    sos = np.ascontiguousarray(np.vstack(sections), dtype=np.float64)
    return ChainDesign(float(fs), (lo, hi), order, notch_hz, float(notch_q), harmonics, sos, tuple(notes))


class Preprocessor:
    """Streaming preprocessing for one stream of `channels` sEMG channels (C++ core).

    `process(block)` takes an (n, channels) float32 or float64 array and returns the same dtype;
    state persists between calls, so any split into blocks gives the same result.
    """

    def __init__(self, design: ChainDesign, channels: int, mean=None, std=None):
        if channels < 1:
            raise ConfigError(f"channels must be >= 1, got {channels}")
        self.design = design
        self._impl = _core.dsp.EmgPreprocessor(design.sos, channels,
                                               None if mean is None else np.asarray(mean, float),
                                               None if std is None else np.asarray(std, float))

    channels = property(lambda self: self._impl.channels)
    mean = property(lambda self: np.asarray(self._impl.mean) if self._impl.has_calibration else None)
    std = property(lambda self: np.asarray(self._impl.std) if self._impl.has_calibration else None)
    repaired_counts = property(lambda self: np.asarray(self._impl.repaired_counts, dtype=np.int64))
    repaired_flags = property(lambda self: np.asarray(self._impl.repaired_flags, dtype=bool))

    def process(self, block: np.ndarray) -> np.ndarray:
        return self._impl.process(block)

    def reset(self) -> None:
        self._impl.reset()

    def clear_flags(self) -> None:
        self._impl.clear_flags()

    def set_calibration(self, mean, std) -> None:
        self._impl.set_calibration(np.asarray(mean, float), np.asarray(std, float))


def calibrate(raw: np.ndarray, design: ChainDesign, settle_s: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel mean/std of the rectified, filtered calibration recording (the z-score stats).

    The first `settle_s` seconds (filter start-up transient) are left out when the recording is
    long enough. A channel with zero spread cannot be normalised and is an error naming it.
    """
    raw = np.asarray(raw)
    if raw.ndim != 2 or raw.shape[0] == 0:
        raise ConfigError(f"calibration recording must be a non-empty (n, channels) array, got shape {raw.shape}")
    pre = Preprocessor(design, raw.shape[1])
    y = pre.process(np.ascontiguousarray(raw, dtype=np.float64))
    skip = int(settle_s * design.fs)
    if y.shape[0] > 4 * skip:
        y = y[skip:]
    mean, std = y.mean(axis=0), y.std(axis=0)
    bad = np.flatnonzero(~(std > 0) | ~np.isfinite(std))
    if bad.size:
        raise ConfigError(f"calibration: channel(s) {bad.tolist()} are flat (std 0); check the electrodes")
    return mean, std


def preprocess(raw: np.ndarray, design: ChainDesign, mean=None, std=None, dtype=np.float32) -> np.ndarray:
    """Offline use: run a whole recording through a fresh chain (the same code as online)."""
    raw = np.ascontiguousarray(raw, dtype=dtype)
    return Preprocessor(design, raw.shape[1], mean, std).process(raw)
