"""`Simulator("uart" | "can", **options)`: the firmware simulator as a library object.

    with Simulator("uart", pty_link="/tmp/exo") as sim:   # background thread
        link = gaitcast.link.open_link(f"uart:{sim.path}")
        ...
    sim.summary()

`SpawnedSimulator(["uart", "--pty-link", PATH, ...], PATH)` runs it in a subprocess
(`python -m gaitcast_sim ...`) instead, which keeps the host's latency measurements free of the
simulator's share of the GIL (add "--realtime" for SCHED_FIFO where allowed).
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from gaitcast_sim.can_sim import CanSimulator
from gaitcast_sim.faults import Faults
from gaitcast_sim.uart import UartSimulator

__all__ = ["Simulator", "UartSimulator", "CanSimulator", "Faults", "SpawnedSimulator"]


def Simulator(kind: str = "uart", faults: Faults | dict | None = None, **options):
    if isinstance(faults, dict):
        faults = Faults(**faults)
    if kind == "uart":
        return UartSimulator(faults=faults, **options)
    if kind == "can":
        return CanSimulator(faults=faults, **options)
    raise ValueError(f"unknown simulator kind {kind!r}: use 'uart' or 'can'")


class SpawnedSimulator:
    """`python -m gaitcast_sim ARGS` in a subprocess, ready once its pty link exists."""

    def __init__(self, args: list[str], link_path: str, ready_timeout_s: float = 10.0) -> None:
        self.link_path = link_path
        self.proc = subprocess.Popen([sys.executable, "-m", "gaitcast_sim", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + ready_timeout_s
        while not Path(link_path).exists():
            if self.proc.poll() is not None:
                out, err = self.proc.communicate()
                raise RuntimeError(f"simulator exited with {self.proc.returncode}: {err.strip()}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"simulator did not create {link_path} within {ready_timeout_s} s")
            time.sleep(0.01)

    @property
    def path(self) -> str:
        return self.link_path

    def stop(self, timeout_s: float = 5.0) -> tuple[str, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        return out, err

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


