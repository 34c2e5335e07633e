"""A Lab Streaming Layer inlet, as in the paper's acquisition setup.

The stream is found by name on this machine only (see gaitcast.online.lsl_env); its channel labels,
nominal rate and units (from the stream's <desc><channels>) are checked against the bundle before
the first sample is used. LSL carries data over TCP, so samples are not lost in transit: the sample
index is the count received, and a stall shows as blocks that arrive late.

Timing and recovery follow gaitcast-rt's LSL source (cpp/rt/lsl_source.cpp), so both hosts apply
one policy. Each block carries its last sample's capture time: its LSL stamp plus the inlet's
time correction (refreshed every 2 s), mapped from liblsl's clock to gaitcast.clock's by an offset
measured around one `local_clock()` call; the session's stale rule judges lateness by it. The
inlet recovers: an outlet that vanishes delivers nothing (the stall policy: hold, then SAFE), one
that comes back with the same source_id is reconnected by liblsl and its fresh samples re-enable
the joint; a stream liblsl cannot recover (no source_id) ends the session as "source lost".
"""
from __future__ import annotations

import array
import collections
import os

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
        from pylsl.util import LostError, TimeoutError as LslTimeout  # deferred: pylsl (lsl extra)
        self._lost_error, self._timeout_error = LostError, LslTimeout
        found = pylsl.resolve_byprop("name", stream_name, 1, resolve_timeout_s)
        if not found:
            raise SourceError(f"lsl:{stream_name}: no LSL stream of that name on this machine within "
                              f"{resolve_timeout_s:g} s; start it (e.g. `gaitcast lsl-replay FILE --name "
                              f"{stream_name}`) or check the name")
        self.name = f"lsl:{stream_name}"
        # recover=True: a vanished outlet with the same source_id is reconnected (the stall policy
        # holds, then goes SAFE, meanwhile); 30 s of buffer. As gaitcast-rt's inlet.
        self._pylsl = pylsl
        self._inlet = pylsl.StreamInlet(found[0], max_buflen=30, max_chunklen=max_chunk, recover=True)
        info = self._inlet.info(timeout=resolve_timeout_s)
        self._source_id, self._hostname = info.source_id(), info.hostname()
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
        self._format = "float32" if info.channel_format() == pylsl.cf_float32 else "double64"
        self._count = 0
        self._correction_s = None           # the last time correction; None: no estimate yet
        self._correction_range = (0.0, 0.0)
        self._stamp_capture = False
        self._delays_ms = array.array("d")  # capture -> arrival per block
        self._piece = max(1, int(round(self.fs / 100)))   # 10 ms blocks out of a larger pull
        self._pending = collections.deque()
        self._inlet.open_stream(timeout=resolve_timeout_s)
        self._refresh_clock(resolve_timeout_s)

    def _refresh_clock(self, timeout_s: float) -> None:
        self._last_refresh_us = host_us()
        # liblsl's clock against gaitcast.clock's, measured (not assumed equal): the midpoint of
        # a reading of ours on either side of one of liblsl's.
        t0 = host_us()
        lsl_now = self._pylsl.local_clock()
        t1 = host_us()
        self._lsl_to_host_us = (t0 + t1) / 2 - lsl_now * 1e6
        try:
            c = self._inlet.time_correction(timeout=timeout_s)
        except (self._timeout_error, self._lost_error):
            return                          # no estimate yet, or reconnecting: keep the last one
        lo, hi = self._correction_range
        self._correction_range = (min(lo, c), max(hi, c)) if self._correction_s is not None else (c, c)
        self._correction_s = c

    def read(self, timeout_s: float = 1.0) -> SampleBlock | None:
        if self._pending:
            return self._pending.popleft()
        try:
            _, ts = self._inlet.pull_chunk(timeout=timeout_s, max_samples=self._buf.shape[0],
                                           dest_obj=self._buf, min_samples=1)
        except self._lost_error:            # liblsl cannot recover this stream
            self.finished = True
            self.end_reason = "source lost"
            return None
        n = len(ts)
        if n == 0:
            return None
        t_arr = host_us()
        x = self._buf[:n].astype(np.float32)
        ts = np.asarray(ts, dtype=np.float64)
        if t_arr - self._last_refresh_us > 2_000_000:
            self._refresh_clock(0.0)
        # Capture times from the first block on, or never: the session's anchor must not mix them
        # with sample counts.
        if self._count == 0:
            self._stamp_capture = self._correction_s is not None
        # One pull can hold a backlog (up to 1 s, released at once after a stall): it is handed on
        # in blocks of at most 10 ms, each stamped by its own last sample, so the stale rule judges
        # each stride boundary by when its own data was captured (or due), not by the backlog's
        # newest sample. Otherwise the backlog's old boundaries would all pass as on time and go
        # out in a burst.
        for a in range(0, n, self._piece):
            b = min(n, a + self._piece)
            blk = SampleBlock(x[a:b], self._count + a, t_arr, ts[a:b])
            if self._stamp_capture and ts[b - 1] > 0:
                capture_us = (ts[b - 1] + self._correction_s) * 1e6 + self._lsl_to_host_us
                blk.t_capture_us = int(round(capture_us))
                self._delays_ms.append((t_arr - capture_us) / 1000.0)
            self._pending.append(blk)
        self._count += n
        return self._pending.popleft()

    def info(self) -> dict:
        """summary.source: the library, the stream, the time correction and capture -> arrival
        per block (gaitcast-rt reports the same keys)."""
        pylsl = self._pylsl
        v = pylsl.library_version()
        out = {"kind": "lsl", "library_version": f"{v // 100}.{v % 100}",
               "config": os.environ.get("LSLAPICFG", ""), "source_id": self._source_id,
               "hostname": self._hostname, "channel_format": self._format, "samples": self._count}
        if self._correction_s is not None:
            lo, hi = self._correction_range
            out["time_correction_ms"] = {"last": self._correction_s * 1e3, "min": lo * 1e3, "max": hi * 1e3}
        if len(self._delays_ms):
            d = np.frombuffer(self._delays_ms, dtype=np.float64)
            out["capture_to_arrival_ms"] = {"blocks": int(d.size), "p50": float(np.percentile(d, 50)),
                                            "p99": float(np.percentile(d, 99)), "max": float(d.max())}
        return out

    def close(self) -> None:
        inlet, self._inlet = getattr(self, "_inlet", None), None
        if inlet is not None:
            inlet.close_stream()
