"""A real `gaitcast run --view` session against the simulator on a pty, for the view's tests:
the runtime's fixture bundle, its recording tiled, the UART simulator with wire-time emulation."""
from __future__ import annotations

import os
import re
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "online"))
from session_fixtures import BUNDLE, bundle_recording, need_runtime, save_recording  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "build" / "test-artifacts"


def gaitcast(*args, **kw) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    return subprocess.Popen([sys.executable, "-m", "gaitcast", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def read_until(proc, pattern: str, timeout_s: float = 60.0) -> re.Match:
    """Read the process's stdout line by line until `pattern` matches (or fail with what it said)."""
    seen = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        r, _, _ = select.select([proc.stdout], [], [], 0.2)
        if r:
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        elif proc.poll() is not None:
            break
    err = proc.stderr.read() if proc.poll() is not None else ""
    raise AssertionError(f"no {pattern!r} in the output: {''.join(seen)}{err}")


class LiveSession:
    """`gaitcast run ... --view 127.0.0.1:0` for `seconds` (None: until `stop()`, at most
    `MAX_S`); `.url`, `.log`, `.proc`."""

    MAX_S = 180.0

    def __init__(self, tmp: Path, seconds: float | None = 12.0, view: str = "127.0.0.1:0", extra=()):
        need_runtime()
        from gaitcast.apps.simulator import SimOptions, SimulatorProcess

        repeats = int((seconds or self.MAX_S) / 3.0) + 2
        data = save_recording(bundle_recording(repeats=repeats), tmp / "data")
        self.sim = SimulatorProcess(tmp / "sim", SimOptions(link="uart"))
        self.log = tmp / "session"
        dur = ("--duration", str(seconds)) if seconds is not None else ()
        self.proc = gaitcast("run", "--bundle", str(BUNDLE), "--source", f"replay:{data}", "--sink",
                             self.sim.sink_spec, "--device-log", str(self.sim.target_log), "--quiet",
                             *dur, "--log", str(self.log), "--view", view, *extra)
        try:
            self.url = read_until(self.proc, r"view: open (http://\S+)").group(1)
        except AssertionError:
            self.close()
            raise

    def wait_rows(self, n: int, timeout_s: float = 30.0) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if csv_rows(self.log) >= n:
                return
            time.sleep(0.05)
        raise AssertionError(f"the session wrote fewer than {n} rows in {timeout_s} s")

    def stop(self, timeout_s: float = 60.0):
        """SIGTERM, as a lab ends a session: the log is closed and the summary printed."""
        self.proc.terminate()
        return self.finish(timeout_s)

    def finish(self, timeout_s: float = 60.0):
        out, err = self.proc.communicate(timeout=timeout_s)
        return self.proc.returncode, out, err

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.communicate()
        self.sim.stop()


def csv_rows(log: Path) -> int:
    try:
        with open(log / "session.csv", "rb") as fh:
            return max(0, fh.read().count(b"\n") - 1)
    except OSError:
        return 0


def csv_table(log: Path) -> list[dict]:
    """The complete rows of session.csv now (a half-written last line is left out)."""
    import csv
    import io

    text = (log / "session.csv").read_text()
    text = text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text)))


__all__ = ["ARTIFACTS", "BUNDLE", "LiveSession", "csv_rows", "csv_table", "gaitcast", "need_runtime",
           "pytest", "read_until"]
