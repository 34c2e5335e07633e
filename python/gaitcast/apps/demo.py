"""`gaitcast demo`: the whole online system on the embedded synthetic default, no hardware.

    synthetic data -> train timing predictor + proposed model + baseline on all subjects but one
    (fine-tuned on the held-out subject's calibration trial, as in the paper's online test)
    -> offline accuracy on the held-out subject -> export the proposed model as a bundle
    -> firmware simulator on a pseudo-terminal -> stream the held-out test trial in real time
    through the C++ runtime loop -> targets over the link -> telemetry -> report.md + summary.json
"""
from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaitcast.metrics import accuracy
from gaitcast.apps.simulator import SimOptions, SimulatorProcess
from gaitcast.data import save_dataset, synth
from gaitcast.data.labels import angle_on_emg_timeline
from gaitcast.online.report import json_clean, write_report
from gaitcast.online.session import OnlineSession
from gaitcast.online.sinks import TargetSink
from gaitcast.online.sources import ReplaySource
from gaitcast.online.steal_attribution import steal_note
from gaitcast.runtime import Runtime
from gaitcast.view.launch import start_view
from gaitcast.online.bus_summary import bus_line


@dataclass
class DemoPlan:
    subjects: int
    speeds: tuple
    trials: int
    duration_s: float
    timing_epochs: int
    main_epochs: int
    finetune_epochs: int
    max_windows: int
    stream_s: float | None     # None: the whole held-out test trial
    batch_size: int = 512      # optim.batch_size; the few windows of a demo need small batches for steps
    cosine_period: int = 20    # optim.cosine_period (epochs); = main_epochs anneals the LR within the run
    seed: int = 0


# Both plans train on small batches with the cosine schedule annealed within the run: with the paper's
# batch of 512 and 20-epoch period a demo made 2-3 optimizer steps per epoch at a nearly constant LR,
# and both models stayed near the mean angle (R2 0.38 held out and on training data alike: under-
# trained, not shifted). Batch 32 costs the same CPU per window and gives ~16x the steps
# (the README's demo section has a run's accuracy and times).
QUICK = DemoPlan(subjects=4, speeds=(3.0,), trials=2, duration_s=30.0, timing_epochs=3, main_epochs=8,
                 finetune_epochs=2, max_windows=160, stream_s=20.0, batch_size=32, cosine_period=8)
# Sized to reach the accuracy of the full-size synthetic evaluation (docs/results.md, proposed
# 4.59 deg at k = 1) in a few minutes on 2 cores: 5 subjects and 6 epochs gave 5.69 deg held out,
# 8 subjects and 10 epochs 4.43 deg (README, "The demo").
FULL = DemoPlan(subjects=8, speeds=(3.0, 4.0), trials=2, duration_s=40.0, timing_epochs=4,
                main_epochs=10, finetune_epochs=3, max_windows=160, stream_s=None, batch_size=32,
                cosine_period=10)


class Progress:
    def __init__(self, total: int, out=print):
        self.total, self.k, self.t0, self.out = total, 0, time.monotonic(), out

    def stage(self, text: str) -> None:
        self.k += 1
        self.out(f"[{self.k}/{self.total} {time.monotonic() - self.t0:6.1f} s] {text}", flush=True)

    def note(self, text: str) -> None:
        self.out(f"    {text}", flush=True)


def _config(plan: DemoPlan, model: str, target: str, variant: str | None = None):
    from gaitcast.training.config import load_config  # deferred: torch (train extra)
    model_table = {"name": model, **({"variant": variant} if variant else {})}
    over = {"model": model_table, "optim": {"seed": plan.seed, "threads": 1, "batch_size": plan.batch_size,
                                            "cosine_period": plan.cosine_period},
            "data": {"max_windows": plan.max_windows},
            "timing": {"epochs": plan.timing_epochs}, "main": {"epochs": plan.main_epochs},
            "finetune": {"target": target, "epochs": plan.finetune_epochs}}
    return load_config(overrides=over)


def _offline(run, recs) -> dict:
    """Accuracy of a trained run on the held-out subject's test recordings (eqs. 10-12)."""
    from gaitcast.training.predict import held_out_accuracy  # deferred: torch (train extra)
    return held_out_accuracy(run, recs, recs)["model"]


def run_demo(out, quick: bool = False, link: str = "uart", print_fn=print, quantize: str = "none",
             budget_deg: float | None = None, view: str | None = None, view_public: bool = False,
             variant: str | None = None) -> dict:
    """The demo; `view` ([HOST:]PORT) serves the live view of its session from the start (the page
    waits while the models train). `variant`: the proposed model's switches (default: gaitcast
    train's, training/defaults.toml; "A,B,C" is the paper's model)."""
    out = Path(out)
    for old in ("session", "device"):          # a rerun must not mix in an earlier run's logs
        if (out / old).is_dir():
            shutil.rmtree(out / old)
    viewer = None
    if view is not None:
        viewer = start_view(out / "session", view, view_public, print_fn=lambda m: print_fn(m, flush=True))
    try:
        return _run_demo(out, quick, link, print_fn, quantize, budget_deg, variant)
    finally:
        if viewer is not None:
            viewer.stop()


def _run_demo(out, quick: bool, link: str, print_fn, quantize: str, budget_deg: float | None = None,
              variant: str | None = None) -> dict:
    from gaitcast.training.export import export_run  # deferred: torch (train extra)
    from gaitcast.training.run import split_target, train_pipeline  # deferred: torch (train extra)
    from gaitcast.training.models import Variant  # deferred: torch (train extra)
    plan = QUICK if quick else FULL
    out.mkdir(parents=True, exist_ok=True)
    pr = Progress(8, print_fn)
    t_start = time.monotonic()

    pr.stage(f"synthetic data: {plan.subjects} subjects x {len(plan.speeds)} speed(s) x {plan.trials} "
             f"trials x {plan.duration_s:g} s")
    ds = synth.generate(subjects=plan.subjects, speeds=plan.speeds, trials=plan.trials,
                        duration_s=plan.duration_s, seed=plan.seed)
    save_dataset(ds, out / "data")
    target = ds.subjects()[-1]
    cfg_p = _config(plan, "proposed", target, variant)
    train, calib, test = split_target(ds, target, cfg_p)
    v = Variant.parse(cfg_p["model"]["variant"])
    vname = str(v)
    proposed_label = f"proposed model ({vname})" + (" + timing predictor" if v.B or v.C else "")
    test = [r for r in test if all(r.key != c.key for c in calib)] or test
    pr.note(f"held-out subject {target}: calibration {', '.join(r.key for r in calib)}; "
            f"test {', '.join(r.key for r in test)}")

    runs = {}
    for k, (name, label) in enumerate((("proposed", proposed_label),
                                       ("stcnn", "baseline (spatio-temporal CNN)"))):
        pr.stage(f"train the {label} on {len(train)} recordings, fine-tune on {target}")
        cfg = _config(plan, name, target, variant if name == "proposed" else None)
        t0 = time.monotonic()
        runs[name] = train_pipeline(train, calib, cfg, out=out / "runs" / name, progress=True,
                                    log=pr.note)
        pr.note(f"trained in {time.monotonic() - t0:.1f} s")

    pr.stage(f"offline accuracy on the held-out subject {target}")
    acc = {name: _offline(run, test) for name, run in runs.items()}
    for name, a in acc.items():
        pr.note(f"{name:9s} RMSE {a['rmse']:.2f} deg  NRMSE {a['nrmse']:.3f}  R2 {a['r2']:.3f}")

    pr.stage(f"export the proposed model ({vname}) as a bundle (ONNX + manifest)"
             + (", precision measured here (--quantize auto)" if quantize == "auto" else
                f", weights quantised ({quantize})" if quantize != "none" else ""))
    choice = None
    if quantize == "auto":  # measured here: the fastest precision within the budget (docs/bundle.md)
        from gaitcast.bundle.choice import DEFAULT_BUDGET_DEG  # deferred: as the imports above

        choice = {"budget_deg": DEFAULT_BUDGET_DEG if budget_deg is None else budget_deg,
                  "hops": 600 if quick else 2000, "log": pr.note}
    parity = export_run(out / "runs" / "proposed", out / "bundle", overwrite=True,
                        data_raw=test[0].emg[: int(10 * test[0].emg_fs)], quantize=quantize,
                        accuracy_recording=list(calib) if quantize == "auto" else None, choice=choice)
    if quantize == "auto":
        from gaitcast.bundle.choice import format_choice  # deferred: as the imports above

        pc = parity.pop("precision_choice")
        for line in format_choice(pc).splitlines():
            pr.note(line.strip())
        quantize = f"auto: {pc['chosen']}"
    pr.note(f"bundle {out / 'bundle'}; ONNX vs torch max deviation {json.dumps(parity, default=str)[:160]}")

    pr.stage(f"start the exoskeleton simulator ({link}, wire-time emulation) on a pseudo-terminal")
    sim = SimulatorProcess(out / "device", SimOptions(link=link))
    pr.note(f"simulator on {sim.pty} -> sink {sim.sink_spec}" + (f"; {sim.realtime}" if sim.realtime else ""))

    rec = test[0]
    dur = plan.stream_s if plan.stream_s is not None else rec.duration_s
    pr.stage(f"stream {rec.key} in real time ({dur:.0f} s) through the C++ loop to the exoskeleton")
    rt = Runtime(out / "bundle")
    sink = None
    try:
        sink = TargetSink(sim.sink_spec, can_log=out / "session" / "can.log" if link == "can" else None)
        session = OnlineSession(rt, ReplaySource(rec, speed=1.0, duration_s=dur), sink, out / "session",
                                device_log=sim.target_log, progress=pr.note,
                                meta={"command": "gaitcast demo", "recording": rec.key})
        s = session.run()
    finally:
        if sink is not None:
            sink.close()
        device = sim.stop()

    pr.stage("report: figures, report.md, summary.json")
    extra = {
        "rmse_proposed": acc["proposed"]["rmse"], "nrmse_proposed": acc["proposed"]["nrmse"],
        "r2_proposed": acc["proposed"]["r2"], "rmse_baseline": acc["stcnn"]["rmse"],
        "nrmse_baseline": acc["stcnn"]["nrmse"], "r2_baseline": acc["stcnn"]["r2"],
        "held_out_subject": target, "streamed_recording": rec.key, "link": link, "quick": quick,
        "proposed_variant": vname,
        "quantize": quantize,
        "loop": s.get("loop", {}), "device": {k: v for k, v in device.items() if not isinstance(v, (dict, list))},
        "demo_seconds": round(time.monotonic() - t_start, 1),
        **({"bus": s["bus"]} if s.get("bus") else {}),
    }
    md = "\n".join([
        "## Proposed model vs baseline on the held-out subject (offline, every window of its test trial)", "",
        f"Held-out subject **{target}**, trained on the other {plan.subjects - 1} subjects and fine-tuned on "
        f"its calibration trial ({', '.join(r.key for r in calib)}).", "",
        "| model | RMSE (deg) | NRMSE | R² |", "|---|---|---|---|",
        f"| proposed ({vname}) | {acc['proposed']['rmse']:.2f} | {acc['proposed']['nrmse']:.3f} | {acc['proposed']['r2']:.3f} |",
        f"| baseline (ST-CNN) | {acc['stcnn']['rmse']:.2f} | {acc['stcnn']['nrmse']:.3f} | {acc['stcnn']['r2']:.3f} |",
        "", f"Demo settings: {'--quick' if quick else 'default'} ({plan}).", ""])
    summary = write_report(out / "session", out, extra_md=md, extra_summary=extra)
    (out / "summary.json").write_text(json.dumps(json_clean(summary), indent=2) + "\n")
    return summary


def print_demo_summary(s: dict, out_dir, print_fn=print) -> None:
    def f(v, nd=2):
        return "n/a" if v is None or v != v else f"{v:.{nd}f}"

    print_fn("")
    print_fn(f"gaitcast demo summary ({out_dir}/report.md)")
    print_fn(f"  accuracy on held-out subject {s['held_out_subject']} (offline):")
    print_fn(f"    proposed ({s['proposed_variant']})  RMSE {f(s['rmse_proposed'])} deg  NRMSE {f(s['nrmse_proposed'], 3)}  R2 {f(s['r2_proposed'], 3)}")
    print_fn(f"    baseline  RMSE {f(s['rmse_baseline'])} deg  NRMSE {f(s['nrmse_baseline'], 3)}  R2 {f(s['r2_baseline'], 3)}")
    print_fn(f"    online (targets sent) RMSE {f(s['rmse_online'])} deg")
    print_fn(f"  end-to-end latency (sample arrival -> device {s['e2e_ends_at']}): p50 {f(s['e2e_p50_ms'], 3)} ms, "
             f"p99 {f(s['e2e_p99_ms'], 3)} ms, max {f(s['e2e_max_ms'], 3)} ms")
    print_fn(f"  lead time (horizon {s['horizon_ms']:g} ms - latency): {f(s['lead_time_ms'])} ms "
             f"(worst {f(s['lead_time_min_ms'])} ms)")
    print_fn(f"  missed deadlines {s['missed_deadlines']}{steal_note(s)}; targets sent {s['targets_sent']}, "
             f"telemetry received {s['telemetry_received']}; send jitter |p99| "
             f"{f(s['send_jitter_ms']['p99'], 3)} ms")

    if (line := bus_line(s)) is not None:
        print_fn(line)
    print_fn(f"  total demo time {s['demo_seconds']} s")
