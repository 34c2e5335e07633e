"""Loop.stats() while the loop runs with a Python sink: the sink (which takes the GIL) must never be
called under the loop's stats lock, which stats() takes. On the old code this hung within seconds
(main thread inside Loop.stats holding the GIL, loop thread in the sink waiting for it)."""
import subprocess
import sys
import textwrap
from pathlib import Path

BUNDLE = Path(__file__).parent / "data" / "decoupled"

SCRIPT = textwrap.dedent(f"""
    import threading, time
    import numpy as np
    from gaitcast.runtime import Runtime
    rt = Runtime({str(BUNDLE)!r})
    got = []
    def sink(p):
        time.sleep(0.0005)
        got.append(int(p["sample_index"]))
    loop = rt.loop(sink=sink, period_s=0.005, realtime_priority=0)
    stop = threading.Event()
    def feed():
        rng = np.random.default_rng(0)
        block = max(1, int(rt.fs * 0.005))
        while not stop.is_set():
            loop.push(rng.standard_normal((block, rt.channels)).astype(np.float32))
            time.sleep(0.005)
    t = threading.Thread(target=feed, daemon=True)
    loop.start(); t.start()
    calls, end = 0, time.monotonic() + 4.0
    while time.monotonic() < end:
        loop.stats(); calls += 1
    stop.set(); loop.stop()
    print("ok", calls, len(got))
""")


def test_stats_from_python_while_the_loop_calls_a_python_sink():
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=90)
    assert r.returncode == 0, r.stderr
    ok, calls, preds = r.stdout.split()
    assert ok == "ok" and int(calls) > 100 and int(preds) > 0, r.stdout
