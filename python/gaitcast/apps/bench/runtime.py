"""`gaitcast bench runtime`: per-hop latency of the C++ runtime (all stages, both models) for the
paper's 8 x 1200 configuration, beside PyTorch eager and onnxruntime from Python running the same
models and the same hop pipeline in the same process, on one core.

The models are the training side's networks (proposed model A,B,C and the timing predictor), randomly
initialised: latency does not depend on the weights. `--bundle` measures an exported bundle instead
(then only the C++ and onnxruntime-from-Python figures, as the torch modules are not in a bundle).
"""
from __future__ import annotations

import time
from pathlib import Path

from gaitcast.apps.bench._common import add_json_arg, pin_one_core, write_json
from gaitcast import dsp
from gaitcast.bundle.machine import cpu_info, describe_machine, mlas_paths, ops_that_ran, runtime_isa
from gaitcast.bundle.quantize import pooled_accuracy_cost, weight_bytes
from gaitcast.data.dataset_args import add_format_arg, dataset_options
from gaitcast.data.loaders import load_dataset, pick_recording
from gaitcast.data.masks import activation_filter, mask_slice
from gaitcast.errors import ConfigError
from gaitcast.predict import recording_for_bundle, runtime_predict
from gaitcast.runtime import Runtime
from gaitcast.data.synth import generate
import json
import numpy as np
import os
import tempfile

STAGES = ("filter", "timing", "masking", "model", "safety", "total")
BENCH_MUSCLES = ("RF", "VL", "VM", "TA", "BF", "ST", "GM", "GL")


def register(sub) -> None:
    p = sub.add_parser("runtime", help="C++ runtime hop latency vs torch eager and onnxruntime (Python)")
    p.add_argument("--hops", type=int, default=10000, help="C++ runtime hops to time (default 10000)")
    p.add_argument("--ref-hops", type=int, default=1000,
                   help="hops for the torch eager and onnxruntime-from-Python references (default 1000)")
    p.add_argument("--channels", type=int, default=8)
    p.add_argument("--fs", type=float, default=1200.0, help="sampling rate, Hz (window = 1 s = fs samples)")
    p.add_argument("--bundle", help="measure this bundle instead of the generated 8 x 1200 models")
    p.add_argument("--run", help="measure a trained run (exported here) instead of random weights")
    p.add_argument("--data", help="a recording (dataset) to feed; with --run and --quantize its knee angle gives "
                                  "the accuracy cost (RMSE of float32 vs quantised against the true angle)")
    add_format_arg(p)
    p.add_argument("--recording", help="SUBJECT/TRIAL in --data (default: the first); a SUBJECT alone: latency on its "
                                       "first trial, the accuracy cost pooled over all its trials")
    p.add_argument("--quantize", nargs="+", choices=("int8", "w8", "w8c"), default=[], metavar="KIND",
                   help="also export quantised bundles (w8, int8) of the same models and measure them side by side")
    p.add_argument("--int8", action="store_true", help="same as --quantize int8")
    add_json_arg(p)
    p.set_defaults(func=run)


def _pct(a, q):
    return float(np.percentile(np.asarray(a, float), q)) if len(a) else float("nan")


def _make_bundle(tmp, C: int, fs: float, raw, quantize: str = "none"):
    from gaitcast.training.export import export_models  # deferred: torch (train extra)
    from gaitcast.training.models import build_model  # deferred: torch (train extra)
    from gaitcast.training.models.proposed import GaitModelExport  # deferred: torch (train extra)
    from gaitcast.training.models.timing import TimingExport, TimingPredictor  # deferred: torch (train extra)
    import torch  # deferred: torch (train extra)


    torch.manual_seed(0)
    L, S = int(round(fs)), int(round(0.05 * fs))
    model = GaitModelExport(build_model("proposed", C, L, "A,B,C").eval()).eval()
    timing = TimingExport(TimingPredictor(C, L).eval()).eval()
    design = dsp.design_chain(fs, band=(20.0, min(500.0, 0.4 * fs)), order=8, notch_hz=50.0)
    mean, std = dsp.calibrate(raw, design)
    bins = 100
    p = (np.arange(bins) + 0.5) / bins
    mask = np.clip(np.stack([np.sin(2 * np.pi * (p + k / C)) for k in range(C)], 1), 0, None) + 0.05
    names = bench_channel_names(C)
    export_models(tmp, model=model, timing=timing, channels=names, fs=fs, window_length=L, stride=S, horizon=S,
                  design=design, mean=mean, std=std, decoupled=True,
                  activation_filter=True, mask=mask, provenance={"run": "bench: random init"}, overwrite=True,
                  quantize=quantize)
    return model, timing


def _raw(C: int, fs: float, seconds: float = 30.0):
    """(n, C) raw sEMG for C channels: the synthetic default's 8 muscles, and beyond 8 (HD-EMG
    counts) those 8 repeated with a different time shift per copy (as costly to process; the
    channel count is what the hop's cost depends on)."""
    base = None
    try:

        ds = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=seconds, emg_fs=fs, seed=0,
                      channels=BENCH_MUSCLES[:min(C, len(BENCH_MUSCLES))])
        base = np.ascontiguousarray(ds.recordings[0].emg, np.float32)
    except Exception:  # e.g. an unusual rate: band-limited noise bursts are as costly to process
        pass
    if base is None:
        rng = np.random.default_rng(0)
        return (rng.standard_normal((int(seconds * fs), C)) * 1e-5).astype(np.float32)
    cols = [np.roll(base[:, c % base.shape[1]], 997 * (c // base.shape[1])) for c in range(C)]
    return np.ascontiguousarray(np.stack(cols, 1), np.float32)


def bench_channel_names(C: int) -> list:
    """The bundle's channel names for C generated channels (unique: copies beyond 8 are CH8, CH9, ...)."""
    return list(BENCH_MUSCLES[:C]) + [f"CH{i}" for i in range(len(BENCH_MUSCLES), C)]


def stream_read_gbps(nbytes: int, seconds: float = 0.4) -> float:
    """Memory-bandwidth reference: one core reading a float32 buffer of `nbytes` (the bundle's
    weights) over and over (numpy's SIMD max: one pass, nothing written), median pass, GB/s. Same
    size as the weights, so it streams from the same cache level or memory as a hop does."""
    a = np.random.default_rng(0).standard_normal(max(nbytes // 4, 1024)).astype(np.float32)
    a.max()
    ts, end = [], time.perf_counter() + seconds
    while time.perf_counter() < end or len(ts) < 5:
        t0 = time.perf_counter_ns()
        a.max()
        ts.append(time.perf_counter_ns() - t0)
    return a.nbytes / float(np.median(ts))


def _weights(bundle) -> int:
    return sum(weight_bytes(f) for f in (Path(bundle) / "timing.onnx", Path(bundle) / "model.onnx") if f.is_file())


def _python_hops(man, raw, run_timing, run_model, hops: int):
    """The hop pipeline in Python around the given model calls: preprocess the stride's samples
    (the C++ chain), window copy, timing, mask slice + filter (numpy), model, angle + clamp."""
    C, L, S = len(man["channels"]), man["window"]["length"], man["window"]["stride"]
    pre = dsp.Preprocessor(dsp.ChainDesign.from_dict(man["filter"]), C, man["calibration"]["mean"],
                           man["calibration"]["std"])
    mask = np.asarray(man["activation_mask"]["values"])
    ring = np.zeros((L, C), np.float32)
    x = pre.process(raw[:L])
    ring[:] = x
    pos, times, cpu = L, [], []
    lo, hi = man["safety"]["min_angle_deg"], man["safety"]["max_angle_deg"]
    for _ in range(hops + 5):
        if pos + S > len(raw):
            pos = 0
        t0, c0 = time.perf_counter_ns(), time.thread_time_ns()
        blk = pre.process(raw[pos:pos + S])
        ring = np.concatenate([ring[S:], blk])
        win = np.ascontiguousarray(ring.T)[None]
        ph = run_timing(win)[0]
        inp = activation_filter(win[0], mask_slice(mask, float(ph[0]), float(ph[1]), L).T)[None]
        g, amp = run_model(inp)
        angle = min(max(float(amp[0, 0]) * float(g[0, 0]) + float(amp[0, 1]), lo), hi)
        times.append(time.perf_counter_ns() - t0)
        cpu.append(time.thread_time_ns() - c0)
        pos += S
    del angle
    return times[5:], cpu[5:]


def _cpp_hops(bundle, raw, hops: int):
    """C++ runtime fed one stride per call, like the loop; stage times are measured inside C++."""
    rt = Runtime(bundle)
    L, S = rt.window_length, rt.stride
    rt.process(raw[:L + 10 * S])  # warm-up: first window + 10 hops
    call_ns, pos, recs = [], L + 10 * S, []
    while len(recs) < hops:
        if pos + S > len(raw):
            pos = 0
        t0 = time.perf_counter_ns()
        out = rt.process(raw[pos:pos + S])
        call_ns.append(time.perf_counter_ns() - t0)
        if len(out):
            recs.append(out)
        pos += S
    return np.concatenate(recs)[:hops], call_ns


def run(args) -> int:
    from gaitcast.training.export import export_run  # deferred: torch (train extra)
    from gaitcast.training.run_folder import load_run  # deferred: torch (train extra)
    if args.hops < 1 or args.ref_hops < 1:
        raise ConfigError("--hops and --ref-hops must be >= 1")
    if args.channels < 1:
        raise ConfigError(f"--channels must be >= 1, got {args.channels}")
    kinds = list(dict.fromkeys((["int8"] if args.int8 else []) + list(args.quantize)))
    if kinds and args.bundle:
        raise ConfigError("--quantize needs the models (--run or the generated ones), not --bundle; "
                          "export a quantised bundle with gaitcast export --quantize and pass it as --bundle")
    pin_one_core()
    print(describe_machine(), flush=True)
    tmp = tempfile.TemporaryDirectory(prefix="gaitcast-bench-")
    model = timing = None
    rec = test_recs = None
    if args.data:

        ds = load_dataset(args.data, **dataset_options(args))
        if args.recording and "/" not in args.recording:
            test_recs = [r for r in ds.recordings if r.subject == args.recording]
            if not test_recs:
                raise ConfigError(f"no recording of subject {args.recording!r} in {args.data}; it holds "
                                  + ", ".join(sorted({r.subject for r in ds.recordings})))
        else:
            test_recs = [pick_recording(ds, args.recording)]
        rec = test_recs[0]
    if args.bundle:
        bundle = Path(args.bundle)
    elif args.run:

        bundle = Path(tmp.name) / "bundle"
        print(f"bench runtime: exporting {args.run} ...", flush=True)
        export_run(args.run, bundle)
        for k in kinds:
            export_run(args.run, Path(tmp.name) / k, quantize=k)
        timing, model = load_run(args.run).export_modules()
    else:
        bundle = Path(tmp.name) / "bundle"
        print(f"bench runtime: exporting randomly initialised {args.channels} x {int(round(args.fs))} models ...", flush=True)
        raw = _raw(args.channels, args.fs)
        model, timing = _make_bundle(bundle, args.channels, args.fs, raw)
        for k in kinds:
            _make_bundle(Path(tmp.name) / k, args.channels, args.fs, raw, quantize=k)
    man = json.loads((bundle / "manifest.json").read_text())
    pc = man.get("precision_choice")
    if pc:  # a bundle chosen by measurement says where: compare that machine with this one
        print(f"bundle precision {pc['chosen']}, chosen by measurement on {pc['machine']['model']} "
              f"({' '.join(pc['machine']['flags'])}) at {pc.get('measured_at', '?')}: {pc['reason']}")
    C, L, S = len(man["channels"]), man["window"]["length"], man["window"]["stride"]
    if rec is not None:

        raw = recording_for_bundle(rec, man)
    elif args.bundle or args.run:
        raw = _raw(C, float(man["fs_hz"]))

    wbytes = _weights(bundle)
    bw_before = stream_read_gbps(wbytes)
    recs, call_ns = _cpp_hops(bundle, raw, args.hops)
    cpp = {s: recs[f"{s}_ns"] / 1e6 for s in STAGES}
    rt = None

    # --- references, same process, same models, one thread.
    import onnxruntime as ort  # deferred: onnxruntime's Python API (checks only; the runtime loads the library itself)

    def session(entry):  # the C++ runtime's options
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        so.add_session_config_entry("session.disable_prepacking", "0" if entry.get("prepack_weights", True) else "1")
        return ort.InferenceSession(str(bundle / entry["file"]), so, providers=["CPUExecutionProvider"])

    ts, ms = session(man["models"]["timing"]), session(man["models"]["model"])
    ort_ns, ort_cpu = _python_hops(man, raw, lambda w: ts.run(None, {"window": w})[0],
                          lambda x: ms.run(None, {"window": x}), args.ref_hops)
    torch_ns = None
    if model is not None:
        import torch  # deferred: torch (train extra)

        torch.set_num_threads(1)
        with torch.inference_mode():
            torch_ns, torch_cpu = _python_hops(man, raw, lambda w: timing(torch.from_numpy(w)).numpy(),
                                    lambda x: tuple(t.numpy() for t in model(torch.from_numpy(x))), args.ref_hops)

    hop50, hop99, hop999, hopmax = (_pct(cpp["total"], q) for q in (50, 99, 99.9, 100))
    ort50 = _pct(ort_ns, 50) / 1e6
    print(f"\ngaitcast bench runtime: {C} x {L} window, stride {S}, {len(recs)} hops, one core "
          f"(ONNX Runtime {ort.__version__}, one intra-op thread)")
    print(f"{'stage':<10}{'p50 ms':>10}{'p99 ms':>10}{'p99.9 ms':>10}{'max ms':>10}")
    for s in STAGES:
        a = cpp[s]
        print(f"{s:<10}{_pct(a, 50):>10.3f}{_pct(a, 99):>10.3f}{_pct(a, 99.9):>10.3f}{_pct(a, 100):>10.3f}")
    cpu_ms = recs["cpu_ns"] / 1e6
    print(f"{'hop CPU':<10}{_pct(cpu_ms, 50):>10.3f}{_pct(cpu_ms, 99):>10.3f}{_pct(cpu_ms, 99.9):>10.3f}"
          f"{_pct(cpu_ms, 100):>10.3f}   (thread CPU time of the hop: without preemption by other processes)")
    print(f"{'py call':<10}{_pct(call_ns, 50) / 1e6:>10.3f}{_pct(call_ns, 99) / 1e6:>10.3f}"
          f"{_pct(call_ns, 99.9) / 1e6:>10.3f}{_pct(call_ns, 100) / 1e6:>10.3f}   (Runtime.process from Python, incl. binding)")
    figures = {"channels": C, "window": L, "stride": S, "hops": int(len(recs)), "ref_hops": args.ref_hops,
               "hop_p50_ms": hop50, "hop_p99_ms": hop99, "hop_p999_ms": hop999, "hop_max_ms": hopmax,
               "stages": {s: {"p50_ms": _pct(cpp[s], 50), "p99_ms": _pct(cpp[s], 99), "p999_ms": _pct(cpp[s], 99.9),
                              "max_ms": _pct(cpp[s], 100)} for s in STAGES},
               "python_call_p50_ms": _pct(call_ns, 50) / 1e6,
               "hop_cpu_p50_ms": _pct(cpu_ms, 50), "hop_cpu_p99_ms": _pct(cpu_ms, 99),
               "onnxruntime_python_hop_cpu_p50_ms": _pct(ort_cpu, 50) / 1e6,
               "load_average_1min": os.getloadavg()[0],
               "onnxruntime_python_hop_p50_ms": ort50, "onnxruntime_python_hop_p99_ms": _pct(ort_ns, 99) / 1e6,
               "speedup_vs_onnxruntime_python": ort50 / hop50,
               "onnxruntime_version": ort.__version__}
    info = cpu_info()
    figures["machine"] = {**info, "mlas_kernels": mlas_paths(info), "gaitcast_runtime_isa": runtime_isa()}

    def ran(b):  # the operators ONNX Runtime ran (after its fusions), per model file
        m = json.loads((Path(b) / "manifest.json").read_text())["models"]
        return {k: sorted(ops_that_ran(Path(b) / e["file"], e.get("prepack_weights", True)))
                for k, e in m.items() if e is not None}

    main_kind = "none" if man.get("quantization") is None else man["quantization"]["kind"]  # --bundle: any
    main_label = "float32" if main_kind == "none" else main_kind
    figures["bundle_precision"] = main_kind
    figures["operators_ran"] = {main_kind: ran(bundle)}
    c50 = _pct(cpu_ms, 50)
    print(f"\nonnxruntime from Python: hop p50 {ort50:.3f} ms, p99 {_pct(ort_ns, 99) / 1e6:.3f} ms "
          f"-> C++ runtime {ort50 / hop50:.2f}x faster at p50 (CPU time: {_pct(ort_cpu, 50) / 1e6:.3f} ms, "
          f"{_pct(ort_cpu, 50) / 1e6 / c50:.2f}x)")
    if torch_ns is not None:
        t50 = _pct(torch_ns, 50) / 1e6
        tc50 = _pct(torch_cpu, 50) / 1e6
        figures.update(torch_hop_p50_ms=t50, torch_hop_p99_ms=_pct(torch_ns, 99) / 1e6, speedup_vs_torch=t50 / hop50,
                       torch_hop_cpu_p50_ms=tc50, speedup_vs_torch_cpu=tc50 / c50)
        print(f"PyTorch eager (1 thread): hop p50 {t50:.3f} ms, p99 {_pct(torch_ns, 99) / 1e6:.3f} ms "
              f"-> C++ runtime {t50 / hop50:.2f}x faster at p50 (CPU time: {tc50:.3f} ms, {tc50 / c50:.2f}x)")
    else:
        figures.update(torch_hop_p50_ms=None, speedup_vs_torch=None)
        print("PyTorch eager: not measured (--bundle holds no torch modules)")
    bw_after = stream_read_gbps(wbytes)
    bw = (bw_before + bw_after) / 2
    figures.update(memory_bandwidth_ref_gbps=bw, memory_bandwidth_ref_before_after_gbps=[bw_before, bw_after],
                   weights_bytes=wbytes)
    models50 = _pct(cpp["timing"], 50) + _pct(cpp["model"], 50)
    engines = [(f"C++ runtime, {main_label} (timing + model stages)", "cpp", wbytes, models50)]
    engines.append((f"onnxruntime from Python, {main_label} (whole hop)", "onnxruntime_python", wbytes, ort50))
    if torch_ns is not None:
        engines.append(("PyTorch eager, float32 (whole hop)", "torch", wbytes, figures["torch_hop_p50_ms"]))
    quant = {}
    for k in kinds:

        qb = Path(tmp.name) / k
        q, _ = _cpp_hops(qb, raw, args.hops)
        q50, q99, qmax = (_pct(q["total_ns"] / 1e6, p) for p in (50, 99, 100))
        qc50, qc99 = _pct(q["cpu_ns"] / 1e6, 50), _pct(q["cpu_ns"] / 1e6, 99)
        a32 = runtime_predict(bundle, raw)["raw_angle_deg"].astype(float)
        aq = runtime_predict(qb, raw)["raw_angle_deg"].astype(float)
        dev = np.abs(aq - a32)
        qw = _weights(qb)
        quant[k] = {"hop_p50_ms": q50, "hop_p99_ms": q99, "hop_max_ms": qmax, "gain_p50": hop50 / q50,
                    "hop_cpu_p50_ms": qc50, "hop_cpu_p99_ms": qc99, "gain_cpu_p50": c50 / qc50, "weights_bytes": qw,
                    "stages_p50_ms": {s_: _pct(q[f"{s_}_ns"] / 1e6, 50) for s_ in STAGES},
                    "angle_dev_vs_fp32_max_deg": float(dev.max()), "angle_dev_vs_fp32_mean_deg": float(dev.mean()),
                    "goals_met": {"p50 <= 1.0 ms": bool(q50 <= 1.0), "p99 <= 1.5 ms": bool(q99 <= 1.5)}}
        figures["operators_ran"][k] = ran(qb)
        engines.append((f"C++ runtime, {k} (timing + model stages)", f"cpp_{k}", qw,
                        _pct(q["timing_ns"] / 1e6, 50) + _pct(q["model_ns"] / 1e6, 50)))
        print(f"{k} bundle (same models): hop p50 {q50:.3f} ms, p99 {q99:.3f} ms, max {qmax:.3f} ms -> "
              f"{hop50 / q50:.2f}x the float32 runtime at p50 (CPU time p50 {qc50:.3f} ms, {c50 / qc50:.2f}x, p99 {qc99:.3f} ms); "
              f"timing {quant[k]['stages_p50_ms']['timing']:.3f} ms, model {quant[k]['stages_p50_ms']['model']:.3f} ms; "
              f"angle deviation from float32 over the recording: max {dev.max():.3f} deg, mean {dev.mean():.3f} deg"
              + ("" if args.run else " (random weights: not an accuracy figure)"))
        if rec is not None and args.run:

            acc = pooled_accuracy_cost(bundle, qb, test_recs)
            quant[k]["accuracy"] = acc
            print(f"  accuracy on {acc['test']} ({acc['predictions']} predictions, raw model angle vs the true angle "
                  f"{man['window']['horizon']} samples ahead): RMSE float32 {acc['rmse_fp32_deg']:.3f} deg, "
                  f"{k} {acc['rmse_quantized_deg']:.3f} deg, dRMSE {acc['delta_rmse_deg']:+.4f} deg")
    if quant:
        figures["quantized"] = quant
        if "int8" in quant:  # the first JSON layout
            figures["int8"] = quant["int8"]
    print(f"\nweight streaming vs a plain read of a {wbytes / 1e6:.1f} MB buffer on this core: "
          f"{bw:.1f} GB/s (before {bw_before:.1f}, after {bw_after:.1f})")
    figures["weight_streaming"] = {}
    for label, key, nb, ms in engines:
        gbps = nb / (ms * 1e6)
        figures["weight_streaming"][key] = {"gbps": gbps, "fraction_of_ref": gbps / bw, "weights_bytes": nb,
                                            "time_ms": ms}
        print(f"  {label}: {nb / 1e6:.1f} MB in {ms:.3f} ms = {gbps:.1f} GB/s ({100 * gbps / bw:.0f} % of the reference)")
    print("operators ONNX Runtime ran (its profiler, after graph fusions): " + "; ".join(
        f"{'float32' if k == 'none' else k}: " + ", ".join(f"{m} {'+'.join(o)}" for m, o in v.items())
        for k, v in figures["operators_ran"].items()))
    print(f"load average (1 min) during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    # The floor of a memory-bound hop: its weight bytes read at the reference rate.
    floor = {main_kind: wbytes / (bw * 1e6), **{k: q["weights_bytes"] / (bw * 1e6) for k, q in quant.items()}}
    figures["bandwidth_floor_ms"] = floor
    goals = [("p50 <= 1.0 ms", hop50 <= 1.0), ("p99 <= 1.5 ms", hop99 <= 1.5),
             (f"p50 <= 1.3x bandwidth floor ({floor[main_kind]:.3f} ms)", hop50 <= 1.3 * floor[main_kind])]
    for k, q in quant.items():
        q["goals_met"][f"p50 <= 1.3x bandwidth floor ({floor[k]:.3f} ms)"] = bool(q["hop_p50_ms"] <= 1.3 * floor[k])
        q["bandwidth_floor_ratio"] = q["hop_p50_ms"] / floor[k]
    figures["bandwidth_floor_ratio"] = hop50 / floor[main_kind]
    if figures["speedup_vs_torch"] is not None:
        goals.append(("speedup vs torch >= 2.5x", figures["speedup_vs_torch"] >= 2.5))
    figures["goals_met"] = {g: bool(ok) for g, ok in goals}
    print(f"goals, {main_label} bundle: " + ", ".join(f"{g}: {'met' if ok else 'NOT met'}" for g, ok in goals))
    for k, q in quant.items():
        qg = dict(q["goals_met"])
        if figures.get("torch_hop_p50_ms"):
            q["speedup_vs_torch"] = figures["torch_hop_p50_ms"] / q["hop_p50_ms"]
            qg["speedup vs torch >= 2.5x"] = bool(q["speedup_vs_torch"] >= 2.5)
            q["goals_met"] = qg
        print(f"goals, {k} bundle: " + ", ".join(f"{g}: {'met' if ok else 'NOT met'}" for g, ok in qg.items()))
    write_json(args.json, figures)
    tmp.cleanup()
    return 0
