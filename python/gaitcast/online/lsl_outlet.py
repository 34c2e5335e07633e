"""Publish a recording as LSL streams (`gaitcast lsl-replay`): the sEMG as NAME, and optionally
the knee angle as NAME-angle for calibration's labels. Pacing comes from ReplaySource, so the
outlet streams in real time (or at a factor) on absolute deadlines.

Every sample is stamped with its acquisition time on the recording's timeline (LSL's clock at the
start of the pass + its index / rate / speed), as an amplifier driver stamps what it digitised, not
when the chunk was pushed: a push delayed by a busy machine then shows as late data downstream
instead of shifting the stamps, and the sEMG and angle streams stay aligned sample for sample.
"""
from __future__ import annotations

import numpy as np

from gaitcast.clock import host_us
from gaitcast.online.lsl_env import import_pylsl
from gaitcast.online.sources.replay import ReplaySource


def _describe(info, labels, unit: str) -> None:
    chans = info.desc().append_child("channels")
    for lab in labels:
        c = chans.append_child("channel")
        c.append_child_value("label", lab)
        c.append_child_value("unit", unit)
        c.append_child_value("type", "EMG" if unit != "deg" else "Angle")


class LslReplay:
    """Streams `recording` through LSL outlets. `run()` blocks until the end (or `loop` forever)
    and returns the number of sEMG samples pushed; `stop()` ends it from another thread."""

    def __init__(self, recording, name: str, speed: float = 1.0, with_angle: bool = False,
                 block_ms: float = 10.0, lsl_config=None, units: str | None = None):
        pylsl = import_pylsl(lsl_config)
        self._clock = pylsl.local_clock
        self.recording, self.name, self.speed, self.block_ms = recording, name, speed, block_ms
        self.units = units or recording.meta.get("emg_units") or recording.meta.get("units") or "V"
        info = pylsl.StreamInfo(name, "EMG", recording.n_channels, recording.emg_fs,
                                pylsl.cf_float32, f"gaitcast-{name}-{recording.key}")
        _describe(info, recording.channels, self.units)
        self._outlet = pylsl.StreamOutlet(info, chunk_size=0, max_buffered=30)
        self._angle_outlet = None
        if with_angle:
            ainfo = pylsl.StreamInfo(f"{name}-angle", "Angle", 1, recording.angle_fs,
                                     pylsl.cf_float32, f"gaitcast-{name}-angle-{recording.key}")
            _describe(ainfo, ["KNEE"], "deg")
            self._angle_outlet = pylsl.StreamOutlet(ainfo, chunk_size=0, max_buffered=30)
        self._stop = False
        self.pushed = 0

    def wait_for_consumers(self, timeout_s: float) -> bool:
        return self._outlet.wait_for_consumers(timeout_s)

    def stop(self) -> None:
        self._stop = True

    def run(self, loop: bool = False, progress=None) -> int:
        rec = self.recording
        while not self._stop:
            src = ReplaySource(rec, speed=self.speed, block_ms=self.block_ms)
            t0, a_next = self._clock(), 0
            while not self._stop:
                blk = src.read(timeout_s=0.2)
                if blk is None:
                    if src.finished:
                        break
                    continue
                n = blk.samples.shape[0]
                idx = np.arange(blk.start_index, blk.end_index)
                self._outlet.push_chunk(blk.samples, (t0 + idx / (rec.emg_fs * self.speed)).tolist())
                self.pushed += n
                if self._angle_outlet is not None:
                    a_end = min(rec.angle.size, int(blk.end_index / rec.emg_fs * rec.angle_fs))
                    if a_end > a_next:
                        stamps = t0 + np.arange(a_next, a_end) / (rec.angle_fs * self.speed)
                        self._angle_outlet.push_chunk(
                            np.asarray(rec.angle[a_next:a_end], np.float32).reshape(-1, 1), stamps.tolist())
                        a_next = a_end
                if progress is not None:
                    progress(blk.end_index / rec.emg_fs, host_us())
            if not loop:
                break
        return self.pushed

    def close(self) -> None:
        self._outlet = self._angle_outlet = None
