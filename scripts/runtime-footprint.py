#!/usr/bin/env python3
"""What a board must provide to run a bundle (docs/deploy.md): weight bytes read per hop, peak
resident memory and CPU time per hop, for the C++ program alone (gaitcast_replay) and for a Python
process running gaitcast.Runtime, on the `gaitcast bench runtime` models (proposed model A,B,C +
timing predictor, 8 channels x 1200 Hz, 1 s window, 50 ms hop, random weights: cost does not depend
on the weights).

    .venv/bin/python scripts/runtime-footprint.py [--replay build/cpp/cpp/examples/gaitcast_replay]

Each measurement is a fresh process under /usr/bin/time -v (peak RSS, user + system CPU), over a
60 s synthetic recording; the CPU per hop is the process's CPU time divided by its hops, start-up
included, so it is an upper bound of the steady-state figure `gaitcast bench runtime` prints.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], env: dict) -> tuple[float, float, str]:
    """Peak RSS (MB), CPU seconds (user + sys) and stdout+stderr of one process."""
    r = subprocess.run(["/usr/bin/time", "-v", *cmd], capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"runtime-footprint: {' '.join(cmd)} failed:\n{r.stdout}\n{r.stderr}")
    rss_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr).group(1))
    user = float(re.search(r"User time \(seconds\): ([\d.]+)", r.stderr).group(1))
    sys_ = float(re.search(r"System time \(seconds\): ([\d.]+)", r.stderr).group(1))
    return rss_kb / 1024.0, user + sys_, r.stdout + r.stderr


PY_CHILD = """
import sys, numpy as np, gaitcast
rt = gaitcast.Runtime(sys.argv[1])
raw = np.load(sys.argv[2])
n = 0
for i in range(0, len(raw), rt.stride):
    n += len(rt.process(raw[i:i + rt.stride]))
print(f"{n} predictions")
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--replay", default=str(REPO / "build/cpp/cpp/examples/gaitcast_replay"),
                    help="the C++-only program (make test-cpp builds it)")
    ap.add_argument("--seconds", type=float, default=60.0, help="recording length (default 60 s)")
    a = ap.parse_args()
    if not Path(a.replay).is_file():
        print(f"runtime-footprint: {a.replay} not found; build it with `make test-cpp`", file=sys.stderr)
        return 1
    if not Path("/usr/bin/time").is_file():
        print("runtime-footprint: /usr/bin/time not found; sudo apt-get install time", file=sys.stderr)
        return 1
    import numpy as np

    from gaitcast.apps.bench.runtime import _make_bundle, _raw, _weights
    from gaitcast.ort import library_path

    C, fs = 8, 1200.0
    with tempfile.TemporaryDirectory() as tmp:
        bundle = Path(tmp) / "bundle"
        raw = _raw(C, fs, a.seconds)
        _make_bundle(bundle, C, fs, raw)
        import json

        names = json.loads((bundle / "manifest.json").read_text())["channels"]
        csv, npy = Path(tmp) / "recording.csv", Path(tmp) / "recording.npy"
        np.savetxt(csv, raw, delimiter=",", header=",".join(names), comments="", fmt="%.9g")
        np.save(npy, raw)
        hops = len(raw) // int(round(0.05 * fs))
        env = dict(os.environ, ORT_DISABLE_TELEMETRY="1", GAITCAST_ORT_LIBRARY=library_path())
        print(f"runtime footprint: {C} x {int(fs)} bundle, {a.seconds:.0f} s recording, {hops} hops of 50 ms")
        print(f"  weights read per hop (timing + model ONNX initialisers): {_weights(bundle) / 1e6:.2f} MB")
        rows = [("C++ alone (gaitcast_replay)",
                 [a.replay, str(bundle), str(csv), "--out", str(Path(tmp) / "p.csv")]),
                ("Python (gaitcast.Runtime.process)", [sys.executable, "-c", PY_CHILD, str(bundle), str(npy)])]
        for label, cmd in rows:
            rss, cpu, out = timed(cmd, env)
            print(f"  {label}: peak RSS {rss:.0f} MB, CPU {cpu:.2f} s = {1e3 * cpu / hops:.2f} ms per hop "
                  f"(start-up included)")
    print(f"  machine: {os.cpu_count()} cores, load average (1 min) {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
