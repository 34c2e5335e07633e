"""A Lab Streaming Layer inlet, as in the paper's acquisition setup.

The stream is found by name on this machine only (see gaitcast.online.lsl_env); its channel labels,
nominal rate and units (from the stream's <desc><channels>) are checked against the bundle before
the first sample is used. LSL carries data over TCP, so samples are not lost in transit: the sample
index is the count received, and a stall shows as blocks that arrive late.
"""
from __future__ import annotations

import numpy as np

from gaitcast.clock import host_us
from gaitcast.online.errors import SourceError
from gaitcast.online.lsl_env import import_pylsl
from gaitcast.online.sources.base import SampleBlock, Source


def _channel_desc(info) -> tuple[list[str], list[str]]:
    labels, units = [], []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty():
        labels.append(ch.child_value("label"))
        units.append(ch.child_value("unit"))
        ch = ch.next_sibling("channel")
    return labels, units


class LslSource(Source):
    def __init__(self, stream_name: str, resolve_timeout_s: float = 5.0, lsl_config=None,
                 max_chunk: int = 0):
        pylsl = import_pylsl(lsl_config)
        from pylsl.util import LostError  # deferred: pylsl (lsl extra)
        self._lost_error = LostError
        found = pylsl.resolve_byprop("name", stream_name, 1, resolve_timeout_s)
        if not found:
            raise SourceError(f"lsl:{stream_name}: no LSL stream of that name on this machine within "
                              f"{resolve_timeout_s:g} s; start it (e.g. `gaitcast lsl-replay FILE --name "
                              f"{stream_name}`) or check the name")
        self.name = f"lsl:{stream_name}"
        self._inlet = pylsl.StreamInlet(found[0], max_buflen=30, max_chunklen=max_chunk, recover=False)
        info = self._inlet.info(timeout=resolve_timeout_s)
        n = info.channel_count()
        labels, units = _channel_desc(info)
        if len(labels) != n or any(not s for s in labels):
            raise SourceError(f"{self.name}: the stream does not label its {n} channels in "
                              "<desc><channels><channel><label>; gaitcast needs muscle codes there to "
                              "check them against the bundle")
        self.channels = tuple(s.strip().upper() for s in labels)
        self.fs = float(info.nominal_srate())
        if self.fs <= 0:
            raise SourceError(f"{self.name}: irregular-rate stream (nominal_srate 0); sEMG must stream "
                              "at a fixed rate")
        uniq = sorted(set(units))
        self.units = uniq[0] if len(uniq) == 1 else ",".join(uniq)
        dtypes = {pylsl.cf_float32: np.float32, pylsl.cf_double64: np.float64}
        if info.channel_format() not in dtypes:
            raise SourceError(f"{self.name}: channel format {info.channel_format()} is not float32 or "
                              "double64; publish sEMG as floating point")
        # liblsl writes straight into this buffer (up to 1 s per pull), in the stream's own dtype.
        self._buf = np.empty((max(1, int(self.fs)), n), dtype=dtypes[info.channel_format()])
        self._count = 0
        self._inlet.open_stream(timeout=resolve_timeout_s)

    def read(self, timeout_s: float = 1.0) -> SampleBlock | None:
        try:
            _, ts = self._inlet.pull_chunk(timeout=timeout_s, max_samples=self._buf.shape[0],
                                           dest_obj=self._buf, min_samples=1)
        except self._lost_error:
            self.finished = True
            return None
        if len(ts) == 0:
            return None
        t_arr = host_us()
        x = self._buf[:len(ts)].astype(np.float32)
        blk = SampleBlock(x, self._count, t_arr, np.asarray(ts, dtype=np.float64))
        self._count += len(ts)
        return blk

    def close(self) -> None:
        inlet, self._inlet = getattr(self, "_inlet", None), None
        if inlet is not None:
            inlet.close_stream()
