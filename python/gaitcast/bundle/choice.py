"""Bundle precision chosen by measurement (`gaitcast export --quantize auto`, `gaitcast bundle choose`;
docs/bundle.md "Choosing the precision").

Which precision is fastest depends on the CPU (ONNX Runtime's int8 and n-bit kernels differ per
instruction set: AVX-512 VNNI, AVX-VNNI, AVX2, NEON dot product), so it is measured, not assumed:
every candidate bundle (float32 and its quantised forms, exported from the same run) is timed through
the C++ runtime on this machine, one stride per call on one core, in interleaved rounds so all see
the same load; its accuracy cost is the RMSE of its raw angle against the float32 bundle's over a
recording's windows. The fastest (the hop's CPU time p50, then p99) whose cost is within the budget is kept, and the
choice with every candidate's figures and the machine goes into manifest.json `precision_choice`.

No torch here: candidates are bundle folders, so the choice can be made on the target machine from
bundles exported elsewhere.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from gaitcast.bundle.machine import cpu_info, mlas_paths
from gaitcast.bundle.manifest import replace_bundle
from gaitcast.bundle.quantize import accuracy_cost
from gaitcast.errors import ConfigError
from gaitcast.predict import recording_for_bundle, runtime_predict
from gaitcast.runtime import Runtime

DEFAULT_BUDGET_DEG = 0.1
CANDIDATES = ("none", "w8", "w8c", "int8")
DEFAULT_HOPS = 2000
ROUNDS = 5


def bundle_kind(manifest: dict) -> str:
    q = manifest.get("quantization")
    return "none" if q is None else str(q["kind"])


def check_budget(budget: float) -> float:
    budget = float(budget)
    if not (budget >= 0 and np.isfinite(budget)):
        raise ConfigError(f"accuracy budget must be a finite number of degrees >= 0, got {budget}")
    return budget


def choose(candidates: dict, budget_deg: float = DEFAULT_BUDGET_DEG) -> dict:
    """The fastest candidate within the budget.

    candidates: {kind: {"hop_cpu_p50_ms", "hop_cpu_p99_ms", "rmse_vs_fp32_deg", ...}}. Speed is the
    hop's thread CPU time (p50, then p99): on a dedicated core it equals the wall time, and on a
    shared one it is the figure other processes' preemption does not scramble (the wall-clock
    figures are recorded beside it). Returns {"chosen", "reason", "budget_rmse_deg", "ranked_by",
    "candidates"} with each candidate's `within_budget` added; raises ConfigError naming every
    candidate's cost when none is within the budget."""
    budget = check_budget(budget_deg)
    if not candidates:
        raise ConfigError("no candidate bundles to choose from")
    figs = {k: {**v, "within_budget": bool(v["rmse_vs_fp32_deg"] <= budget)} for k, v in candidates.items()}
    ok = [k for k, v in figs.items() if v["within_budget"]]
    if not ok:
        costs = ", ".join(f"{k} {v['rmse_vs_fp32_deg']:.3f} deg" for k, v in figs.items())
        raise ConfigError(f"no candidate is within the accuracy budget of {budget:g} deg RMSE vs float32 ({costs}); "
                          "raise the budget (--budget) or include float32 (--candidates none,...)")
    speed = {k: (f["hop_cpu_p50_ms"], f["hop_cpu_p99_ms"]) for k, f in figs.items()}
    best = min(ok, key=lambda k: speed[k])
    faster_out = [k for k in figs if k not in ok and speed[k] < speed[best]]
    reason = (f"{best}: fastest hop (CPU time p50 {speed[best][0]:.3f} ms) of those within {budget:g} deg "
              f"({', '.join(ok)})")
    if faster_out:
        reason += "; faster but over the budget: " + ", ".join(
            f"{k} ({speed[k][0]:.3f} ms, {figs[k]['rmse_vs_fp32_deg']:.3f} deg)" for k in faster_out)
    return {"chosen": best, "reason": reason, "budget_rmse_deg": budget,
            "ranked_by": "hop thread CPU time p50, then p99 (C++ runtime)", "candidates": figs}


def time_hops(bundles: dict, raw: np.ndarray, hops: int = DEFAULT_HOPS, rounds: int = ROUNDS) -> dict:
    """{kind: {hop_p50_ms, hop_p99_ms, hop_cpu_p50_ms, hop_cpu_p99_ms, hops}}: the C++ runtime of each
    bundle fed one stride per call (as the loop does) on one core, `rounds` interleaved rounds."""
    if hops < rounds:
        raise ConfigError(f"timing needs at least {rounds} hops per candidate, got {hops}")
    old = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    try:
        if old:
            os.sched_setaffinity(0, {min(old)})
        rts = {k: Runtime(b) for k, b in bundles.items()}
        L, S = next(iter(rts.values())).window_length, next(iter(rts.values())).stride
        if len(raw) < L + 12 * S:
            raise ConfigError(f"the timing recording has {len(raw)} samples; it needs at least {L + 12 * S}")
        pos = {}
        for k, rt in rts.items():
            rt.process(raw[:L + 10 * S])  # first window + 10 hops of warm-up
            pos[k] = L + 10 * S
        wall = {k: [] for k in rts}
        cpu = {k: [] for k in rts}
        per = -(-hops // rounds)
        for _ in range(rounds):
            for k, rt in rts.items():
                n = 0
                while n < per:
                    if pos[k] + S > len(raw):
                        pos[k] = 0
                    out = rt.process(raw[pos[k]:pos[k] + S])
                    pos[k] += S
                    if len(out):
                        wall[k].append(out["total_ns"])
                        cpu[k].append(out["cpu_ns"])
                        n += len(out)
    finally:
        if old:
            os.sched_setaffinity(0, old)
    res = {}
    for k in rts:
        w, c = np.concatenate(wall[k])[:hops] / 1e6, np.concatenate(cpu[k])[:hops] / 1e6
        res[k] = {"hop_p50_ms": float(np.percentile(w, 50)), "hop_p99_ms": float(np.percentile(w, 99)),
                  "hop_cpu_p50_ms": float(np.percentile(c, 50)), "hop_cpu_p99_ms": float(np.percentile(c, 99)),
                  "hops": int(len(w))}
    return res


def accuracy_vs_fp32(bundles: dict, recs) -> dict:
    """{kind: {rmse_vs_fp32_deg, max_abs_vs_fp32_deg, predictions, [delta_rmse_vs_truth_deg]}}: each
    bundle's raw angle (C++ runtime) against the float32 bundle's over the recordings' windows, and,
    where a recording has the true angle, the change of RMSE against it."""
    if "none" not in bundles:
        raise ConfigError("the accuracy cost is measured against the float32 bundle: include it among the candidates")
    man = json.loads((Path(bundles["none"]) / "manifest.json").read_text())
    H, fs = man["window"]["horizon"], float(man["fs_hz"])
    dev = {k: [] for k in bundles}
    err = {k: [] for k in bundles}
    for rec in recs:
        raw = recording_for_bundle(rec, man)
        preds = {k: runtime_predict(b, raw) for k, b in bundles.items()}
        ang = {k: p["raw_angle_deg"].astype(float) for k, p in preds.items()}
        idx = preds["none"]["sample_index"]
        ok = np.all([np.isfinite(a) for a in ang.values()], axis=0)
        truth = None
        if getattr(rec, "angle", None) is not None and len(rec.angle):
            t = (idx + H) / fs
            truth = np.interp(t, np.arange(len(rec.angle)) / rec.angle_fs, rec.angle)
            tok = ok & (t <= (len(rec.angle) - 1) / rec.angle_fs)
        for k, a in ang.items():
            dev[k].append(a[ok] - ang["none"][ok])
            if truth is not None:
                err[k].append(a[tok] - truth[tok])
    out = {}
    for k in bundles:
        d = np.concatenate(dev[k]) if dev[k] else np.zeros(0)
        if not len(d):
            raise ConfigError("the accuracy recording gives no finite prediction to compare; use a longer recording")
        f = {"rmse_vs_fp32_deg": float(np.sqrt(np.mean(d ** 2))), "max_abs_vs_fp32_deg": float(np.abs(d).max()),
             "predictions": int(len(d))}
        if err[k] and err["none"]:
            e, e0 = np.concatenate(err[k]), np.concatenate(err["none"])
            f["rmse_vs_truth_deg"] = float(np.sqrt(np.mean(e ** 2)))
            f["delta_rmse_vs_truth_deg"] = f["rmse_vs_truth_deg"] - float(np.sqrt(np.mean(e0 ** 2)))
        out[k] = f
    return out


def _check_same_models(bundles: dict) -> None:
    mans = {k: json.loads((Path(b) / "manifest.json").read_text()) for k, b in bundles.items()}
    for k, m in mans.items():
        if bundle_kind(m) != k:
            raise ConfigError(f"candidate {bundles[k]} is {bundle_kind(m)!r}, listed as {k!r}")
    ref = mans["none"] if "none" in mans else next(iter(mans.values()))
    for k, m in mans.items():
        for field in ("channels", "fs_hz", "window", "variant", "calibration"):
            if m[field] != ref[field]:
                raise ConfigError(f"candidate bundles differ in {field!r} ({bundles[k]}): they must be exports of "
                                  "the same run")
        if m["provenance"].get("run") != ref["provenance"].get("run"):
            raise ConfigError(f"candidate {bundles[k]} comes from run {m['provenance'].get('run')!r}, the others from "
                              f"{ref['provenance'].get('run')!r}: candidates must be exports of the same run")


def measure_and_choose(bundles: dict, recs, budget_deg: float = DEFAULT_BUDGET_DEG, hops: int = DEFAULT_HOPS,
                       timing_raw: np.ndarray | None = None, allowed=None, log=None) -> dict:
    """Time and score candidate bundles ({kind: folder}) and choose among `allowed` (default: all)
    (see `choose`); the float32 bundle is measured as the accuracy reference either way. The figures
    also name the machine, ONNX Runtime's version and the load, so a choice says where it holds."""
    check_budget(budget_deg)
    unknown = [k for k in bundles if k not in CANDIDATES]
    if unknown:
        raise ConfigError(f"unknown candidate kind(s) {unknown}; choose from {', '.join(CANDIDATES)}")
    recs = list(recs)
    if not recs:
        raise ConfigError("choosing a precision needs a recording to measure the accuracy cost on (--data)")
    if "none" not in bundles:
        raise ConfigError("the float32 bundle is the accuracy reference: include it among the candidates "
                          "(it is kept only if it is also the fastest)")
    _check_same_models(bundles)
    log = log or (lambda s: None)
    log(f"precision choice: accuracy cost of {', '.join(bundles)} vs float32 on "
        f"{', '.join(f'{r.subject}/{r.trial}' for r in recs)}")
    acc = accuracy_vs_fp32(bundles, recs)
    man = json.loads((Path(bundles["none"]) / "manifest.json").read_text())
    raw = timing_raw if timing_raw is not None else recording_for_bundle(recs[0], man)
    load0 = os.getloadavg()[0]
    log(f"precision choice: timing {hops} hops of each through the C++ runtime (load average {load0:.2f})")
    t0 = time.time()
    lat = time_hops(bundles, raw, hops)
    import onnxruntime as ort  # deferred: onnxruntime, loaded after gaitcast has turned its telemetry off

    info = cpu_info()
    figs = {k: {**lat[k], **acc[k]} for k in bundles}
    allowed = tuple(bundles) if allowed is None else tuple(allowed)
    choice = choose({k: f for k, f in figs.items() if k in allowed}, budget_deg)
    for k in bundles:
        if k not in allowed:
            choice["candidates"][k] = {**figs[k], "within_budget": None, "not_a_candidate": True}
    choice.update(method="measured: C++ runtime hop latency (one stride per call, one core, interleaved rounds) "
                         "and RMSE of the raw angle vs the float32 bundle",
                  machine={**info, "mlas_kernels": mlas_paths(info)}, onnxruntime_version=ort.__version__,
                  load_average_start_end=[load0, os.getloadavg()[0]], timing_seconds=round(time.time() - t0, 1),
                  accuracy_test=[f"{r.subject}/{r.trial}" for r in recs],
                  measured_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    return choice


def parse_candidates(text: str | None) -> tuple:
    """'none,w8,int8' (or 'float32' for none) -> a tuple of kinds, float32 always measured first."""
    if text is None:
        return CANDIDATES
    kinds = tuple(dict.fromkeys("none" if k.strip() in ("float32", "fp32") else k.strip()
                                for k in text.split(",") if k.strip()))
    bad = [k for k in kinds if k not in CANDIDATES]
    if bad or not kinds:
        raise ConfigError(f"--candidates {text!r}: choose from {', '.join(CANDIDATES)} (none = float32)")
    return kinds


def export_auto(export_candidate, out, recs, *, budget_deg: float = DEFAULT_BUDGET_DEG, candidates=None,
                hops: int = DEFAULT_HOPS, overwrite: bool = False, log=None) -> dict:
    """Export every candidate with `export_candidate(kind, folder)` (-> its parity dict) into a
    temporary folder, measure, choose, and write the chosen one to `out`. float32 is always exported
    (it is the accuracy reference) but kept only when it is also allowed among `candidates`.
    Returns the chosen export's parity dict with the choice under 'precision_choice'."""
    kinds = parse_candidates(candidates) if not isinstance(candidates, tuple) else candidates
    check_budget(budget_deg)
    if not recs:
        raise ConfigError("--quantize auto measures each precision's accuracy cost on a recording: pass --data "
                          "DATA (and --recording SUBJECT/TRIAL; default the run's target subject)")
    out = Path(out)
    if out.exists() and not overwrite:
        raise ConfigError(f"{out} exists; pass --force (overwrite=True) to replace it")
    with tempfile.TemporaryDirectory(prefix="gaitcast-precision-") as d:
        folders, parities = {}, {}
        for k in ("none",) + tuple(x for x in kinds if x != "none"):
            folders[k] = Path(d) / k
            parities[k] = export_candidate(k, folders[k])
        choice = measure_and_choose(folders, recs, budget_deg, hops, allowed=kinds, log=log)
        chosen, parity = choice["chosen"], dict(parities[choice["chosen"]])
        accuracy = None
        if chosen != "none":  # the chosen bundle's own record, as `--quantize KIND --data` writes it
            accuracy = accuracy_cost(folders["none"], folders[chosen], recs[0])
            parity[chosen] = {**parity[chosen], "accuracy": accuracy}
        write_chosen(folders, choice, out, overwrite=overwrite, accuracy=accuracy)
        return {**parity, "precision_choice": choice}


def write_chosen(bundles: dict, choice: dict, out, overwrite: bool = False, accuracy: dict | None = None) -> Path:
    """Copy the chosen candidate to `out` with `precision_choice` (and a quantised one's `accuracy`)
    in its manifest, atomically (a temporary sibling renamed into place)."""
    src = Path(bundles[choice["chosen"]])

    def fill(tmp: Path) -> None:
        for f in src.iterdir():
            if f.is_file():
                shutil.copy2(f, tmp / f.name)
        man = json.loads((tmp / "manifest.json").read_text())
        man["precision_choice"] = choice
        if accuracy is not None:
            man["quantization"]["accuracy"] = accuracy
            man["provenance"].setdefault("parity", {}).setdefault(choice["chosen"], {})["accuracy"] = accuracy
        (tmp / "manifest.json").write_text(json.dumps(man, indent=1) + "\n")

    return replace_bundle(out, overwrite, fill)


def format_choice(choice: dict) -> str:
    lines = [f"precision choice on {choice['machine']['model']} ({' '.join(choice['machine']['flags'])}), "
             f"ONNX Runtime {choice['onnxruntime_version']}, load average "
             + " -> ".join(f"{x:.2f}" for x in choice["load_average_start_end"]) + ":",
             f"  {'bundle':<8}{'CPU p50':>9}{'CPU p99':>9}{'wall p50':>10}{'wall p99':>10}{'RMSE vs f32':>13}"
             f"{'max':>8}  within {choice['budget_rmse_deg']:g} deg"]
    for k, f in choice["candidates"].items():
        lines.append(f"  {('float32' if k == 'none' else k):<8}{f['hop_cpu_p50_ms']:>9.3f}{f['hop_cpu_p99_ms']:>9.3f}"
                     f"{f['hop_p50_ms']:>10.3f}{f['hop_p99_ms']:>10.3f}{f['rmse_vs_fp32_deg']:>13.4f}"
                     f"{f['max_abs_vs_fp32_deg']:>8.3f}  "
                     + ("reference only" if f.get("not_a_candidate") else "yes" if f["within_budget"] else "no"))
    lines.append(f"  (ms per hop; CPU = the hop's thread CPU time, what the choice ranks by)")
    lines.append(f"  chosen: {choice['reason']}")
    return "\n".join(lines)
