"""Keep a virtual machine's CPUs from halting while a session runs.

On a VM an idle vCPU halts (HLT exits to the host), and waking it again is up to the host. A busy
loop at SCHED_IDLE on each CPU means the vCPUs never halt: every thread of the session (and any
other process) still preempts it at once, a wake-up no longer waits for the host to resume a
halted vCPU, and the time the host takes a running vCPU away is counted as steal. It does not
remove the host's stalls (docs/online.md, "Measured with `gaitcast bench online`": ten minutes
over UART with it still had 7 misses). The price is CPU time: the spinners use whatever the CPUs
would otherwise idle away (SCHED_IDLE yields to even nice 19 work almost entirely).
"""
from __future__ import annotations

import os
import subprocess
import sys

_SPIN = """import os, sys
cpu = int(sys.argv[1])
os.sched_setaffinity(0, {cpu})
os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
parent = os.getppid()
while os.getppid() == parent:
    for _ in range(200000):
        pass
"""


class KeepAwake:
    """One SCHED_IDLE busy-loop process per CPU in `cpus` (default: all this process may use)."""

    def __init__(self, cpus=None):
        try:
            self.cpus = sorted(cpus if cpus is not None else os.sched_getaffinity(0))
        except (AttributeError, OSError):
            self.cpus = []
        self._procs: list[subprocess.Popen] = []

    def start(self) -> "KeepAwake":
        for c in self.cpus:
            self._procs.append(subprocess.Popen([sys.executable, "-S", "-c", _SPIN, str(c)],
                                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                                stderr=subprocess.DEVNULL))
        return self

    @property
    def running(self) -> int:
        return sum(1 for p in self._procs if p.poll() is None)

    def stop(self) -> None:
        for p in self._procs:
            if p.poll() is None:
                p.terminate()
        for p in self._procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self._procs = []

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
