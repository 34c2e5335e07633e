"""The emulated exoskeleton for the demo and the tests: `gaitcast-sim` in its own process on a
pseudo-terminal, with its per-target log (device receive and apply times) and, for CAN, its
candump log.

The simulator stands in for a microcontroller with a CPU of its own, so it is given real-time
priority when the host permits it (otherwise the rest of a loaded machine shows up as wire
latency); whether it got it is reported.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from gaitcast.online.errors import SinkError
from gaitcast_sim.simulator import Simulator, SpawnedSimulator


@dataclass
class SimOptions:
    link: str = "uart"                  # uart | can (slcan over a pty)
    wire_time: bool = True              # emulate 921600 baud 8N1 / 1 Mbit/s CAN frame times
    baud: int = 921600
    faults: list[str] = field(default_factory=list)   # gaitcast-sim fault flags, e.g. ["--drop-rate", "0.05"]
    realtime_priority: int = 70


class SimulatorProcess:
    def __init__(self, folder, options: SimOptions | None = None):
        o = options or SimOptions()
        if o.link not in ("uart", "can"):
            raise SinkError(f"simulator link {o.link!r}: use uart or can")
        self.options = o
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.pty = str(self.folder / f"exo-{o.link}.pty")
        if os.path.lexists(self.pty):
            os.unlink(self.pty)
        self.target_log = self.folder / "device_targets.csv"
        self.summary_json = self.folder / "device_summary.json"
        args = [o.link, "--pty-link", self.pty, "--target-log", str(self.target_log),
                "--summary-json", str(self.summary_json)]
        if o.link == "uart":
            args += ["--baud", str(o.baud)] + (["--wire-time"] if o.wire_time else [])
        else:
            self.can_log = self.folder / "device_can.log"
            args += ["--interface", "slcan", "--candump-log", str(self.can_log)]
            args += ["--frame-time"] if o.wire_time else []
        args += list(o.faults)
        try:
            self._sim = SpawnedSimulator(args, self.pty)
        except RuntimeError as exc:
            raise SinkError(f"could not start the simulator ({' '.join(args)}): {exc}") from exc
        self.realtime = ""
        try:
            os.sched_setscheduler(self._sim.proc.pid, os.SCHED_FIFO, os.sched_param(o.realtime_priority))
        except (OSError, AttributeError) as exc:
            self.realtime = f"simulator not real-time ({getattr(exc, 'strerror', exc)})"
        # A microcontroller has a CPU of its own: keep the simulator off the CPU the session's loop
        # takes (the last allowed one, gaitcast.realtime.split_cpus), where it would wait for compute.
        try:
            cpus = sorted(os.sched_getaffinity(0))
            if len(cpus) >= 2:
                for tid in os.listdir(f"/proc/{self._sim.proc.pid}/task"):
                    os.sched_setaffinity(int(tid), set(cpus[:-1]))
        except (OSError, AttributeError):
            pass

    @property
    def sink_spec(self) -> str:
        if self.options.link == "uart":
            return f"uart:{self.pty}@{self.options.baud}"
        return f"can:slcan:{self.pty}"

    def stop(self) -> dict:
        out, err = self._sim.stop()
        if self.summary_json.is_file():
            try:
                return json.loads(self.summary_json.read_text())
            except json.JSONDecodeError:
                pass
        return {"stdout": out[-2000:], "stderr": err[-2000:]}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class InProcessCanSimulator:
    """The simulated actuator on python-can's virtual bus, which exists only inside one process:
    `gaitcast run --sink can:virtual[:CHANNEL]` runs it on a thread of its own process. It shares
    the host's GIL, so its latency figures are not those of a separate device (use can:slcan over
    a pseudo-terminal, the demo's default, to measure)."""

    def __init__(self, folder, channel: str = "gaitcast", start_angle_deg: float = 10.0):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.target_log = self.folder / "device_targets.csv"
        self.channel = channel
        try:
            self._sim = Simulator("can", interface="virtual", channel=channel,
                                  target_log=str(self.target_log), start_angle_deg=start_angle_deg)
            self._sim.start()
        except (RuntimeError, ValueError) as exc:
            raise SinkError(f"could not start the simulator on the virtual CAN bus {channel!r}: {exc}") from exc

    @property
    def sink_spec(self) -> str:
        return f"can:virtual:{self.channel}"

    def stop(self) -> dict:
        self._sim.stop()
        try:
            return dict(self._sim.summary())
        except Exception as exc:  # the summary is a courtesy; the session log has the figures
            return {"error": repr(exc)}
