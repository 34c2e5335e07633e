"""Offline prediction over a whole recording with the runtime's exact semantics, for the `onnx` and
`torch` engines of `gaitcast predict` (the `cpp` engine is gaitcast.Runtime itself).

Same windows (ending at L-1, L-1+S, ...), the same preprocessing chain (gaitcast.dsp), the training
side's mask slice and activation filter (gaitcast.data.masks), the same bad-sample hold policy and
the runtime's own bad-sample scan and safety filter (cpp/src/{sample_quality,safety}.cpp through the
binding), so the three engines can be compared prediction by prediction.
"""
from __future__ import annotations

import numpy as np

from gaitcast.errors import DataError
from gaitcast import dsp
from gaitcast.data.masks import activation_filter, mask_slice
from gaitcast import _core
from gaitcast.runtime import FLAGS, Runtime
from pathlib import Path
import csv
import json

_rt = _core.runtime

FIELDS = ("sample_index", "angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end", "flags")


def window_ends(n: int, L: int, S: int) -> np.ndarray:
    return np.arange(L - 1, n, S, dtype=np.int64)


def bad_samples(raw: np.ndarray, quality: dict, fs: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per sample: bad (n,) and, per kind, (n,) bool, from the runtime's own SampleQuality scan."""
    raw = np.ascontiguousarray(raw, np.float32)
    flat_n = int(round((quality.get("flat_s") or 0.0) * fs))
    per = _rt.sample_flags(raw, float(fs), flat_n, float(quality.get("flat_eps") or 0.0),
                           float(quality.get("saturation_abs") or 0.0))
    kinds = {k: (per & FLAGS[k]) > 0 for k in ("NONFINITE_INPUT", "SATURATED", "FLAT")}
    return kinds["NONFINITE_INPUT"] | kinds["SATURATED"] | kinds["FLAT"], kinds


def apply_safety(raw_angle: np.ndarray, hold: np.ndarray, safety: dict, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(angle, flags) per prediction from the runtime's own SafetyFilter (cpp/src/safety.cpp)."""
    return _rt.safety_filter(np.asarray(raw_angle, np.float64), np.asarray(hold, bool),
                             float(safety["min_angle_deg"]), float(safety["max_angle_deg"]),
                             float(safety["max_rate_deg_s"]), float(safety.get("hold_angle_deg", 0.0)), float(dt))


def offline_predict(manifest: dict, raw: np.ndarray, run_timing, run_model, batch: int = 256) -> dict:
    """Predictions for a whole recording (n, C) raw float32.

    run_timing(windows (B, C, L) float32) -> (B, 2) phases; run_model(inputs (B, C, L)) -> dict with
    'pattern' (B,) and 'amplitude' (B, 2), or 'angle' (B,). Returns a dict of arrays (FIELDS + raw_angle_deg).
    """
    raw = np.ascontiguousarray(raw, np.float32)
    C = len(manifest["channels"])
    if raw.ndim != 2 or raw.shape[1] != C:
        raise DataError(f"recording has shape {raw.shape}; the bundle expects (n, {C}) channels {manifest['channels']}")
    fs = float(manifest["fs_hz"])
    L, S = manifest["window"]["length"], manifest["window"]["stride"]
    design = dsp.ChainDesign.from_dict(manifest["filter"])
    cal = manifest["calibration"]
    x = dsp.preprocess(raw, design, np.asarray(cal["mean"]), np.asarray(cal["std"]))  # (n, C) float32
    ends = window_ends(len(raw), L, S)
    decoupled = manifest["variant"]["decoupled"]
    use_filter = manifest["variant"]["activation_filter"]
    has_timing = manifest["models"].get("timing") is not None
    mask = np.asarray(manifest["activation_mask"]["values"]) if use_filter else None
    N = len(ends)
    res = {k: np.full(N, np.nan, np.float32) for k in ("pattern", "mu", "sigma", "phase_start", "phase_end", "raw_angle_deg")}
    for b0 in range(0, N, batch):
        e = ends[b0:b0 + batch]
        win = np.stack([x[i - L + 1:i + 1].T for i in e]).astype(np.float32)  # (B, C, L)
        if has_timing:
            ph = np.asarray(run_timing(win), np.float32).reshape(len(e), 2)
            res["phase_start"][b0:b0 + len(e)], res["phase_end"][b0:b0 + len(e)] = ph[:, 0], ph[:, 1]
        if use_filter:
            inp = np.stack([activation_filter(w, mask_slice(mask, float(p[0]), float(p[1]), L).T)
                            for w, p in zip(win, ph)])
        else:
            inp = win
        out = run_model(inp)
        sl = slice(b0, b0 + len(e))
        if decoupled:
            g = np.asarray(out["pattern"], np.float32).reshape(-1)
            amp = np.asarray(out["amplitude"], np.float32).reshape(-1, 2)
            res["pattern"][sl], res["mu"][sl], res["sigma"][sl] = g, amp[:, 0], amp[:, 1]
            angle = amp[:, 0].astype(np.float64) * g + amp[:, 1]
        else:
            angle = np.asarray(out["angle"], np.float64).reshape(-1)
        o = manifest.get("output", {})
        res["raw_angle_deg"][sl] = (o.get("angle_scale", 1.0) * angle + o.get("angle_offset", 0.0)).astype(np.float32)
    # Hold policy: trusted only when the whole window is clean (no bad sample in [e-L+1, e]).
    F = FLAGS
    bad, kinds = bad_samples(raw, manifest.get("quality") or {}, fs)
    last_bad = np.where(bad, np.arange(len(raw)), -1)
    np.maximum.accumulate(last_bad, out=last_bad)
    hold = (ends - last_bad[ends]) < L
    in_flags = np.zeros(N, np.uint32)
    prev = np.concatenate([[-1], ends[:-1]])
    for name, k in kinds.items():
        cs = np.concatenate([[0], np.cumsum(k)])
        in_flags |= np.where(cs[ends + 1] - cs[prev + 1] > 0, F[name], 0).astype(np.uint32)
    angle, sf = apply_safety(res["raw_angle_deg"], hold, manifest["safety"], S / fs)
    res.update(sample_index=ends, angle_deg=angle, flags=sf | in_flags)
    return res


def onnx_functions(bundle):
    """run_timing / run_model over the bundle's ONNX files with onnxruntime (Python), one thread."""
    import onnxruntime as ort  # deferred: onnxruntime's Python API (checks only; the runtime loads the library itself)

    bundle = Path(bundle)

    man = json.loads((bundle / "manifest.json").read_text())
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1

    def session(entry):
        return ort.InferenceSession(str(bundle / entry["file"]), so, providers=["CPUExecutionProvider"])

    t = session(man["models"]["timing"]) if man["models"].get("timing") else None
    m = session(man["models"]["model"])
    names = man["models"]["model"]["outputs"]

    def run_timing(win):
        return np.concatenate([t.run(None, {"window": w[None]})[0] for w in win])

    def run_model(inp):
        outs = [m.run(None, {"window": w[None]}) for w in inp]
        return {n: np.concatenate([o[i] for o in outs]) for i, n in enumerate(names)}

    return run_timing, run_model


def runtime_predict(bundle, raw: np.ndarray, block_sizes=None, seed: int = 0) -> dict:
    """The C++ engine over a whole recording, fed in blocks (`block_sizes`: an int, 'random' for
    random sizes 1..4 strides, or None for one stride)."""
    rt = Runtime(bundle)
    raw = np.ascontiguousarray(raw, np.float32)
    n = len(raw)
    rng = np.random.default_rng(seed)
    parts, pos = [], 0
    while pos < n:
        if block_sizes == "random":
            m = int(rng.integers(1, 4 * rt.stride + 1))
        else:
            m = int(block_sizes or rt.stride)
        parts.append(rt.process(raw[pos:pos + m]))
        pos += m
    p = np.concatenate(parts) if parts else np.zeros(0, rt._impl.process(raw[:0]).dtype)
    return {name: p[name] for name in p.dtype.names}


def recording_for_bundle(rec, manifest: dict) -> np.ndarray:
    """The recording's raw EMG as (n, C) float32 in the bundle's channel order (picked by name)."""
    want = list(manifest["channels"])
    have = list(rec.channels)
    missing = [c for c in want if c not in have]
    if missing:
        raise DataError(f"recording {rec.subject}/{rec.trial} has channels {have}; the bundle needs {want} "
                        f"(missing {missing}). Record those channels or export a bundle for these.")
    if abs(float(rec.emg_fs) - float(manifest["fs_hz"])) > 1e-6 * float(manifest["fs_hz"]):
        raise DataError(f"recording {rec.subject}/{rec.trial} is sampled at {rec.emg_fs:g} Hz; the bundle at "
                        f"{manifest['fs_hz']:g} Hz. Resample the recording or export a bundle at its rate.")
    return np.ascontiguousarray(rec.emg[:, [have.index(c) for c in want]], np.float32)


def write_csv(path, res: dict) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(FIELDS)
        for i in range(len(res["sample_index"])):
            w.writerow([int(res["sample_index"][i])] + [f"{float(res[k][i]):.9g}" for k in FIELDS[1:-1]]
                       + [int(res["flags"][i])])
