"""What every sample source delivers: raw sEMG blocks stamped when they reached the host."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitcast.online.errors import SourceError


@dataclass
class SampleBlock:
    """`samples` (n, C) float32 raw sEMG in the bundle's units; `start_index` counts samples from
    the stream's start (a jump means samples were lost); `t_arrival_us` is the host monotonic time
    at which the block became available to gaitcast. `t_capture_us`, where the source stamps its
    samples (LSL), is when the block's last sample was captured, on the same host clock: the stale
    rule then judges lateness by it instead of by the sample count (stream_clock.StreamAnchor)."""

    samples: np.ndarray
    start_index: int
    t_arrival_us: int
    timestamps: np.ndarray | None = None   # the source's own per-sample times (LSL), if any
    t_capture_us: int | None = None

    @property
    def end_index(self) -> int:
        return self.start_index + self.samples.shape[0]


class Source:
    """Base of the sample sources. `read(timeout_s)` returns the next block, or None when nothing
    arrived within the timeout (a stall) or the stream ended (`finished` tells which; then
    `end_reason`, if set, says why, e.g. "source lost")."""

    name = "source"
    channels: tuple[str, ...] = ()
    fs: float = 0.0
    units: str = "V"
    finished = False
    end_reason = ""

    def read(self, timeout_s: float) -> SampleBlock | None:  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:
        pass

    def info(self) -> dict | None:
        """What the source reports about itself in the session summary (`summary.source`), if any."""
        return None

    def true_angle(self):
        """(angle_deg array, fs) of the ground truth on the stream's clock, or None if unknown."""
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def check_against_bundle(source: Source, channels, fs: float, units: str | None = None) -> None:
    """Refuse a source whose channel names/count, rate or units differ from the bundle's."""
    want, have = tuple(channels), tuple(source.channels)
    if len(have) != len(want):
        raise SourceError(f"{source.name}: {len(have)} channels {list(have)} but the bundle expects "
                          f"{len(want)} {list(want)}; stream the muscles the model was trained on")
    if have != want:
        raise SourceError(f"{source.name}: channels {list(have)} do not match the bundle's "
                          f"{list(want)} (names and order must agree); reorder or rename the stream")
    if abs(float(source.fs) - float(fs)) > 1e-6 * float(fs):
        raise SourceError(f"{source.name}: sampling rate {source.fs} Hz but the bundle expects {fs} Hz; "
                          "resample the stream or use a bundle trained at this rate")
    if units is not None and source.units and source.units != units:
        raise SourceError(f"{source.name}: units {source.units!r} but the bundle expects {units!r}; "
                          "scale the stream to the bundle's units")
