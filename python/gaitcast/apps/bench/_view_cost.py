"""`gaitcast bench online --view`: what the live view costs the session, measured in one run.

Sessions back to back, the same bundle, recording, link and duration, alternated: without a
viewer, then `--view-rounds` times (default 1) with the view and `VIEWERS` viewers (one of them
stuck: it never reads) and without a viewer again. The sessions without a viewer give the
run-to-run noise; the view costs nothing measurable when the viewed sessions' mean total p99
differs from the unviewed ones' mean by no more than the unviewed ones differ among themselves.

The view runs as `gaitcast run --view` runs it (launch.py: its own process, nice 10, off the
loop's CPU); the viewers are another process (a browser is one too), reading Server-Sent Events
as a browser's EventSource does (gaitcast.view.client).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from gaitcast.view.launch import start_view

VIEWERS = 3


def arms(rounds: int = 1) -> list[tuple[str, bool]]:
    """no viewer, then `rounds` x (view + viewers, no viewer): alternated, so a drift of the
    machine's load shows in the noise rather than as the view's cost."""
    out = [("no viewer (1)", False)]
    for r in range(rounds):
        out += [(f"view + viewers ({r + 1})" if rounds > 1 else "view + viewers", True),
                (f"no viewer ({r + 2})", False)]
    return out


class Viewers:
    """The view of `folder` and VIEWERS readers of it for `seconds`, started before the session."""

    def __init__(self, folder: Path, seconds: float):
        self.view = start_view(folder, "127.0.0.1:0", print_fn=lambda m: None)
        self.clients = subprocess.Popen(
            [sys.executable, "-m", "gaitcast.view.client", self.view.url, str(VIEWERS), f"{seconds:g}", "--slow"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def stop(self) -> list[dict]:
        try:
            out, _ = self.clients.communicate(timeout=60)
            got = json.loads(out.strip().splitlines()[-1]) if out.strip() else []
        except (subprocess.TimeoutExpired, json.JSONDecodeError):
            self.clients.kill()
            self.clients.communicate()
            got = []
        self.view.stop()
        return got


def arm_summary(name: str, viewed: bool, s: dict, viewers: list[dict] | None) -> dict:
    return {"arm": name, "viewers": viewed, "total_p50_ms": s["e2e_p50_ms"], "total_p99_ms": s["e2e_p99_ms"],
            "total_max_ms": s["e2e_max_ms"], "missed_deadlines": s["missed_deadlines"],
            "targets_sent": s["targets_sent"], "compute_p99_ms": s["stages_ms"]["compute"]["p99"],
            "wait_p99_ms": s["stages_ms"]["wait"]["p99"], "viewer_updates": viewers}


def verdict(arms: list[dict]) -> dict:
    """Noise: the spread (max - min) of the unviewed sessions' total p99; the view's cost: the mean
    viewed total p99 minus the mean unviewed one."""
    un = [a["total_p99_ms"] for a in arms if not a["viewers"]]
    vi = [a["total_p99_ms"] for a in arms if a["viewers"]]
    noise = max(un) - min(un)
    diff = sum(vi) / len(vi) - sum(un) / len(un)
    return {"noise_total_p99_ms": noise, "viewed_minus_unviewed_total_p99_ms": diff,
            "within_noise": bool(abs(diff) <= noise),
            "missed_unviewed": [a["missed_deadlines"] for a in arms if not a["viewers"]],
            "missed_viewed": [a["missed_deadlines"] for a in arms if a["viewers"]]}


def report(arms: list[dict], ver: dict, print_fn=print) -> None:
    print_fn("")
    print_fn("view cost, same run (sessions in this order):")
    for r in arms:
        extra = ""
        if r["viewer_updates"]:
            rates = [f"{u['per_s']:.1f}/s" if "per_s" in u else ("stuck" if u.get("slow") else u.get("error", "?"))
                     for u in r["viewer_updates"]]
            extra = f"; viewers received {', '.join(rates)}"
        print_fn(f"  {r['arm']:15s} total p50 {r['total_p50_ms']:.3f} ms, p99 {r['total_p99_ms']:.3f} ms, "
                 f"max {r['total_max_ms']:.3f} ms; missed deadlines {r['missed_deadlines']} of "
                 f"{r['targets_sent']} sent{extra}")
    print_fn(f"  run-to-run noise (the sessions without a viewer): their total p99 spans "
             f"{ver['noise_total_p99_ms']:.3f} ms")
    print_fn(f"  with the view: mean total p99 {ver['viewed_minus_unviewed_total_p99_ms']:+.3f} ms against theirs: "
             + ("within the noise" if ver["within_noise"] else "BEYOND the noise"))
