"""The session report: report.md and PNG figures, drawn from a session log alone.

`gaitcast report SESSION` and the demo both call `write_report`, so the figures can be redrawn from
any saved log. Figures: angles (true, predicted, exoskeleton-measured), latency per stage
(histograms), and deadlines (send-time jitter against the 50 ms grid, missed deadlines marked).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from gaitcast.online.latency import STAGE_NAMES, latency_summary, send_jitter_ms, stage_ms
from gaitcast.metrics import accuracy
from gaitcast.online.session_log import SessionLog, load_session

STAGE_HELP = {
    "queue": "block arrival -> handed to the runtime loop",
    "wait": "in the loop's queue until its 50 ms cycle",
    "compute": "runtime: filter, timing predictor, mask, model, safety",
    "send": "prediction ready -> SET_TARGET frame written",
    "wire": "frame written -> device received it (t_rx_us)",
    "device": "device received -> controller applied it",
    "total": "block arrival -> applied (or received / reply read, without later stamps)",
}


END_TEXT = {"apply": "device apply", "rx": "device receive (no apply times logged)",
            "reply": "the host reading the device's reply (no device clock on this link: an upper bound)"}


def session_summary(log: SessionLog) -> dict:
    c = log.columns
    lat = latency_summary(c, log.horizon_ms, log.period_ms,
                          skipped_boundaries=int(log.meta.get("counters", {}).get("skipped_boundaries", 0)))
    action = c["action"]
    acc = accuracy(c["angle_deg"], c["true_deg"])
    return {
        **{k: v for k, v in lat.items()},
        "targets": int(len(log)),
        "targets_sent": int(np.count_nonzero(action == "sent")),
        "targets_held": int(np.count_nonzero(action == "held")),
        "telemetry_received": int(np.count_nonzero(np.isfinite(c["t_rx_us"]))),
        "rmse_online": acc["rmse"], "nrmse_online": acc["nrmse"], "r2_online": acc["r2"],
        "counters": log.meta.get("counters", {}),
        "events": len(log.meta.get("events", [])),
        # Steal attribution needs the session's /proc/stat samples: kept from its closing summary.
        **{k: v for k, v in (log.meta.get("summary") or {}).items()
           if k.startswith("missed_deadlines_") or k == "steal_attribution"},
    }


def json_clean(v):
    """NaN/inf become null (strict JSON); numpy scalars become Python numbers."""
    if isinstance(v, dict):
        return {str(k): json_clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_clean(x) for x in v]
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


def _fmt(v, nd=2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.{nd}f}" if isinstance(v, float) else str(v)


def _figures(log: SessionLog, out: Path) -> dict[str, str]:
    import matplotlib  # deferred: matplotlib (figures only)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred: matplotlib (figures only)

    c = log.columns
    files = {}
    speed = float(log.meta.get("speed", 1.0) or 1.0)       # host ms -> stream ms
    t = c["t_stream_s"] + log.horizon_ms * speed / 1000.0  # the time each target is meant for
    fig, ax = plt.subplots(figsize=(11, 4))
    ax.plot(t, c["true_deg"], color="k", lw=1.2, label="true (recorded)")
    ax.plot(t, c["angle_deg"], color="tab:blue", lw=1.0, label=f"predicted ({log.horizon_ms * speed:g} ms ahead)")
    # The device measured its joint when the target arrived: place it at that moment of the stream.
    t_meas = c["t_stream_s"] + (c["t_rx_us"] - c["t_arrival_us"]) * speed / 1e6
    ax.plot(t_meas, c["measured_deg"], color="tab:orange", lw=1.0, label="exoskeleton measured")
    ax.set_xlabel("stream time (s)")
    ax.set_ylabel("knee flexion (deg)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Knee angle: recorded, predicted and tracked by the exoskeleton")
    fig.tight_layout()
    fig.savefig(out / "angles.png", dpi=110)
    plt.close(fig)
    files["angles"] = "angles.png"

    sent = c["action"] == "sent"
    st = stage_ms({k: (v[sent] if k != "action" else v) for k, v in c.items()})   # as the tables
    names = list(STAGE_NAMES)
    fig, axes = plt.subplots(2, 4, figsize=(13, 5.5))
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    for ax, name in zip(axes.ravel(), names):
        v = st[name][np.isfinite(st[name])]
        if v.size:
            ax.hist(v, bins=40, color="tab:green" if name == "total" else "tab:blue")
            ax.axvline(np.percentile(v, 99, method="inverted_cdf"), color="r", lw=1, ls="--", label="p99")
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(f"{name}\n{STAGE_HELP[name]}", fontsize=7.5)
        ax.set_xlabel("ms", fontsize=8)
    fig.suptitle("Latency per stage")
    fig.tight_layout()
    fig.savefig(out / "latency.png", dpi=110)
    plt.close(fig)
    files["latency"] = "latency.png"

    fig, ax = plt.subplots(figsize=(11, 3.5))
    w = c["t_written_us"]
    ok = np.isfinite(w)
    j = send_jitter_ms(w, log.period_ms)
    ax.plot(c["t_stream_s"][ok], j, ".", ms=2, color="tab:blue", label="send time - 50 ms grid")
    late = ((w - c["t_arrival_us"]) > log.period_ms * 1000) | ~ok
    if late.any():
        ax.plot(c["t_stream_s"][late], np.zeros(int(late.sum())), "rx", label="missed deadline")
    ax.set_xlabel("stream time (s)")
    ax.set_ylabel("ms")
    ax.set_title(f"Send jitter and missed deadlines ({int(late.sum())} missed)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "deadlines.png", dpi=110)
    plt.close(fig)
    files["deadlines"] = "deadlines.png"
    return files


def _steal_lines(s: dict) -> list[str]:
    """Missed deadlines against hypervisor steal (docs/online.md "Missed deadlines and steal")."""
    att = s.get("steal_attribution")
    if att is None:
        return []
    cost = att.get("sampler", {})
    lines = [f"Of these, **{s.get('missed_deadlines_during_steal', 0)}** fell where the hypervisor stole "
             f"the loop's CPU, {s.get('missed_deadlines_during_host_steal', 0)} where it stole any CPU, "
             f"{s.get('missed_deadlines_during_stall', 0)} in a stall of the sampler's CPU (no sample for "
             f"20 ms past its period) and {s.get('missed_deadlines_unexplained', 0)} with neither "
             f"({s.get('missed_deadlines_steal_unknown', 0)} could not be placed); /proc/stat sampled every "
             f"{_fmt(cost.get('period_ms'), 0)} ms ({cost.get('policy') or 'n/a'}), {cost.get('samples', 0)} "
             f"samples, {_fmt(cost.get('cpu_ms'), 1)} ms of CPU in all.", ""]
    misses = att.get("misses") or []
    if misses:
        lines += ["| kind | sample | interval (ms) | data late (ms) | hop compute (ms) | steal on the loop's "
                  "CPU (ms) | steal, all CPUs (ms) | longest sampler gap (ms) |", "|---|---|---|---|---|---|---|---|"]
        for m in misses[:50]:
            span = (m["t1_us"] - m["t0_us"]) / 1000 if m.get("t0_us") is not None else None
            lines.append(f"| {m['kind']} | {m.get('sample_index')} | {_fmt(span, 1)} | "
                         f"{_fmt(m.get('data_late_ms'), 1)} | {_fmt(m.get('compute_ms'), 1)} | "
                         f"{_fmt(m.get('loop_cpu_steal_ms'), 0)} | {_fmt(m.get('host_steal_ms'), 0)} | "
                         f"{_fmt(m.get('sampler_gap_ms'), 1)} |")
        lines.append("")
    return lines


def write_report(session, out=None, extra_md: str = "", extra_summary: dict | None = None) -> dict:
    """Draw the figures and write report.md (and summary.json) into `out` (default: the session
    folder). Returns the summary."""
    log = session if isinstance(session, SessionLog) else load_session(session)
    out = Path(out) if out is not None else log.folder
    out.mkdir(parents=True, exist_ok=True)
    s = session_summary(log)
    if extra_summary:
        s.update(extra_summary)
    files = _figures(log, out)
    m = log.meta
    lines = [
        "# gaitcast online session", "",
        f"- bundle: `{m.get('bundle', 'n/a')}`", f"- source: `{m.get('source', 'n/a')}`",
        f"- sink: `{m.get('sink', 'n/a')}`",
        f"- horizon {log.horizon_ms:g} ms, period {log.period_ms:g} ms; {s['targets']} stride "
        f"boundaries, {s['targets_sent']} targets sent, {s['targets_held']} held, "
        f"{s['telemetry_received']} telemetry frames matched", "",
        extra_md,
        "## Accuracy of the sent targets", "",
        "| RMSE (deg) | NRMSE | R² |", "|---|---|---|",
        f"| {_fmt(s['rmse_online'])} | {_fmt(s['nrmse_online'], 3)} | {_fmt(s['r2_online'], 3)} |", "",
        f"![angles]({files['angles']})", "",
        "## Latency", "",
        "| stage | what | n | p50 (ms) | p99 (ms) | max (ms) |", "|---|---|---|---|---|---|",
    ]
    for name, st in s["stages_ms"].items():
        lines.append(f"| {name} | {STAGE_HELP[name]} | {st['n']} | {_fmt(st['p50'], 3)} | "
                     f"{_fmt(st['p99'], 3)} | {_fmt(st['max'], 3)} |")
    lines += [
        "", f"Lead time (horizon − total latency): p50 {_fmt(s['lead_time_ms'])} ms, worst "
        f"{_fmt(s['lead_time_min_ms'])} ms. Total latency ends at "
        f"{END_TEXT.get(s['e2e_ends_at'], 'n/a')}.", "",
        f"![latency]({files['latency']})", "",
        "## Deadlines", "",
        f"Missed deadlines: **{s['missed_deadlines']}** (a target not written within one period of "
        "its window's last sample arriving, never written, or a stride boundary the loop skipped). "
        f"Send jitter against the {log.period_ms:g} ms grid: |p50| {_fmt(s['send_jitter_ms']['p50'], 3)} ms, "
        f"|p99| {_fmt(s['send_jitter_ms']['p99'], 3)} ms, max {_fmt(s['send_jitter_ms']['max'], 3)} ms.", "",
        *_steal_lines(s),
        f"![deadlines]({files['deadlines']})", "",
    ]
    ev = m.get("events", [])
    if ev:
        lines += ["## Events", "", "| host time (s) | kind | detail |", "|---|---|---|"]
        t0 = ev[0]["t_us"]
        for e in ev[:200]:
            detail = ", ".join(f"{k}={v}" for k, v in e.items() if k not in ("kind", "t_us"))
            lines.append(f"| {(e['t_us'] - t0) / 1e6:.3f} | {e['kind']} | {detail} |")
        if len(ev) > 200:
            lines.append(f"| | ... | {len(ev) - 200} more in session.json |")
        lines.append("")
    if s["counters"]:
        lines += ["## Counters", "", "| counter | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in sorted(s["counters"].items())]
        lines.append("")
    (out / "report.md").write_text("\n".join(lines))
    (out / "summary.json").write_text(json.dumps(json_clean(s), indent=2) + "\n")
    return s
