"""`gaitcast bench dsp`: throughput of the C++ preprocessing chain vs scipy.signal.sosfilt.

Both run on the same data in the same process, pinned to one core: whole-recording blocks and
50 ms hops (60 samples at 1200 Hz, the online case, where per-call overhead dominates).
"""
from __future__ import annotations

import time

import numpy as np

from gaitcast.apps.bench._common import add_json_arg, pin_one_core, write_json
from gaitcast import dsp


def register(sub) -> None:
    p = sub.add_parser("dsp", help="preprocessing chain throughput vs scipy")
    p.add_argument("--channels", type=int, default=8)
    p.add_argument("--fs", type=float, default=1200.0)
    p.add_argument("--seconds", type=float, default=60.0, help="length of the test signal")
    p.add_argument("--hop", type=int, default=60, help="samples per online block (60 = 50 ms at 1200 Hz)")
    p.add_argument("--repeats", type=int, default=5, help="best of N")
    add_json_arg(p)
    p.set_defaults(func=run)


def _best(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(channels=8, fs=1200.0, seconds=60.0, hop=60, repeats=5) -> dict:
    from scipy import signal  # deferred: scipy (filter design only; a board runs stored coefficients)


    design = dsp.design_chain(fs)
    n = int(seconds * fs)
    x = np.random.default_rng(0).standard_normal((n, channels)) * 0.05
    mean, std = np.full(channels, 0.04), np.full(channels, 0.03)
    hops = [np.ascontiguousarray(x[i:i + hop]) for i in range(0, n, hop)]
    hops32 = [h.astype(np.float32) for h in hops]
    zi0 = np.zeros((design.sos.shape[0], 2, channels))

    def cpp_block():
        dsp.Preprocessor(design, channels, mean, std).process(x)

    def cpp_hops():
        p = dsp.Preprocessor(design, channels, mean, std)
        for h in hops32:
            p.process(h)

    def scipy_block():
        signal.sosfilt(design.sos, x, axis=0)

    def scipy_hops():
        zi = zi0.copy()
        for h in hops:
            _, zi = signal.sosfilt(design.sos, h, axis=0, zi=zi)

    t = {name: _best(fn, repeats) for name, fn in
         [("cpp_block", cpp_block), ("cpp_hop", cpp_hops), ("scipy_block", scipy_block), ("scipy_hop", scipy_hops)]}
    return {
        "channels": channels, "fs": fs, "seconds": seconds, "hop_samples": hop,
        "sections": int(design.sos.shape[0]),
        "x_realtime": seconds / t["cpp_hop"],
        "x_realtime_block": seconds / t["cpp_block"],
        "scipy_x_realtime_hop": seconds / t["scipy_hop"],
        "scipy_x_realtime_block": seconds / t["scipy_block"],
        "speedup_vs_scipy_hop": t["scipy_hop"] / t["cpp_hop"],
        "speedup_vs_scipy_block": t["scipy_block"] / t["cpp_block"],
        "cpp_us_per_hop": 1e6 * t["cpp_hop"] / len(hops),
        "scipy_us_per_hop": 1e6 * t["scipy_hop"] / len(hops),
    }


def run(args) -> int:
    pin_one_core()
    r = measure(args.channels, args.fs, args.seconds, args.hop, args.repeats)
    print(f"preprocessing chain, {r['channels']} ch @ {r['fs']:g} Hz, {r['sections']} SOS sections, "
          f"{r['seconds']:g} s of signal, one core")
    print(f"  C++ chain, {r['hop_samples']}-sample hops : {r['x_realtime']:10.0f} x real time "
          f"({r['cpp_us_per_hop']:.1f} us/hop)   [filter + notch + rectify + z-score]")
    print(f"  scipy sosfilt, hops     : {r['scipy_x_realtime_hop']:10.0f} x real time "
          f"({r['scipy_us_per_hop']:.1f} us/hop)   [filter only]")
    print(f"  C++ chain, one block    : {r['x_realtime_block']:10.0f} x real time")
    print(f"  scipy sosfilt, one block: {r['scipy_x_realtime_block']:10.0f} x real time")
    print(f"  speed-up vs scipy: {r['speedup_vs_scipy_hop']:.1f}x per hop, {r['speedup_vs_scipy_block']:.2f}x per block")
    write_json(args.json, r)
    return 0
