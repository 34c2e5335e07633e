"""Export a trained run to a bundle: timing.onnx + model.onnx + manifest.json (docs/bundle.md).

`write_bundle` is the one place a manifest is written (the export command and the test fixtures use
it); `export_onnx` traces a torch module to one self-contained, checker-clean ONNX file (opset 17);
`export_run` does both for a run trained by gaitcast.training and checks ONNX Runtime against torch
on random and real windows (<= 1e-4).
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

import gaitcast
from gaitcast.errors import BundleError, ConfigError

OPSET = 17
SCHEMA_VERSION = 1
PARITY_TOL = 1e-4

DEFAULT_SAFETY = {
    # Knee flexion range of a knee exoskeleton and a rate the actuator can follow; bundles carry
    # them as data (override with `gaitcast export --min-angle/--max-angle/--max-rate`).
    "min_angle_deg": -5.0, "max_angle_deg": 120.0, "max_rate_deg_s": 800.0, "hold_angle_deg": 0.0,
}
DEFAULT_QUALITY = {
    # flat: a channel whose raw value does not change for 25 ms (a lost electrode / stuck ADC);
    # saturation: off unless the amplifier's range is given (`--saturation`), in raw units.
    "flat_s": 0.025, "flat_eps": 0.0, "saturation_abs": None, "gap_tolerance_samples": 0.5,
}


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _model_entry(name: str, data: bytes, outputs) -> dict:
    return {"file": name, "sha256": sha256_bytes(data), "size_bytes": len(data), "input": "window",
            "outputs": list(outputs)}


def write_bundle(out, *, channels, fs: float, window_length: int, stride: int, horizon: int, design,
                 mean, std, model_onnx: bytes, decoupled: bool, activation_filter: bool,
                 timing_onnx: bytes | None = None, mask=None, safety: dict | None = None,
                 quality: dict | None = None, provenance: dict | None = None,
                 overwrite: bool = False, quantization: str | None = None) -> Path:
    """Write a bundle folder atomically (a temporary folder renamed into place: never half-written)."""
    out = Path(out)
    channels = [str(c) for c in channels]
    C = len(channels)
    if C < 1:
        raise ConfigError("bundle needs at least one channel name")
    mean, std = np.asarray(mean, float).ravel(), np.asarray(std, float).ravel()
    if mean.shape != (C,) or std.shape != (C,):
        raise ConfigError(f"calibration mean/std must have {C} values (one per channel), got {mean.shape}/{std.shape}")
    if activation_filter and (mask is None or timing_onnx is None):
        raise ConfigError("the activation filter needs the principal mask and the timing predictor")
    if mask is not None:
        mask = np.asarray(mask, float)
        if mask.ndim != 2 or mask.shape[1] != C:
            raise ConfigError(f"activation mask must be (bins, {C}), got {mask.shape}")
    design_d = design.to_dict() if hasattr(design, "to_dict") else dict(design)
    model_outputs = ["pattern", "amplitude"] if decoupled else ["angle"]
    manifest = {
        "format": "gaitcast-bundle",
        "schema_version": SCHEMA_VERSION,
        "channels": channels,
        "fs_hz": float(fs),
        "window": {"length": int(window_length), "stride": int(stride), "horizon": int(horizon),
                   "window_s": window_length / fs, "stride_s": stride / fs, "horizon_s": horizon / fs,
                   "layout": "(1, C, L) float32, channels first; window ending at sample e covers [e-L+1, e]"},
        "filter": design_d,
        "calibration": {"mean": mean.tolist(), "std": std.tolist()},
        "activation_mask": ({"bins": int(mask.shape[0]), "values": mask.tolist()} if mask is not None else None),
        "variant": {"decoupled": bool(decoupled), "activation_filter": bool(activation_filter)},
        "models": {
            "timing": _model_entry("timing.onnx", timing_onnx, ["phase"]) if timing_onnx is not None else None,
            "model": _model_entry("model.onnx", model_onnx, model_outputs),
        },
        "quantization": quantization,
        "output": {
            "quantity": "knee flexion angle (flexion positive)", "units": "deg",
            "horizon_s": horizon / fs,
            "formula": "angle = mu * pattern + sigma" if decoupled else "angle",
            "angle_scale": 1.0, "angle_offset": 0.0,
            "timing": "phase = [phase_start, phase_end] in [0, 1) of the window's first and last sample",
        },
        "safety": {**DEFAULT_SAFETY, **(safety or {})},
        "quality": {**DEFAULT_QUALITY, **(quality or {})},
        "provenance": {"gaitcast_version": gaitcast.__version__, **(provenance or {})},
    }
    if out.exists():
        if not overwrite:
            raise ConfigError(f"{out} exists; pass --force (overwrite=True) to replace it")
        if not (out / "manifest.json").is_file():
            raise ConfigError(f"{out} exists and is not a bundle; refusing to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a bundle is an ordinary folder
    try:
        (tmp / "model.onnx").write_bytes(model_onnx)
        if timing_onnx is not None:
            (tmp / "timing.onnx").write_bytes(timing_onnx)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def read_manifest(bundle) -> dict:
    """The manifest of a bundle after the runtime's own checks (schema, fields, sizes, hashes)."""
    from gaitcast import _core

    bundle = Path(bundle)
    _core.runtime.check_bundle(str(bundle))
    return json.loads((bundle / "manifest.json").read_text())


class PhaseFromCircle:
    """Wraps a timing predictor that outputs (B, 4) = [cos, sin] of the start and end phase into one
    that outputs (B, 2) phases in [0, 1) (atan2 inside the traced graph)."""

    def __new__(cls, net):
        import torch

        class _Wrap(torch.nn.Module):
            def __init__(self, inner):
                super().__init__()
                self.inner = inner

            def forward(self, window):
                z = self.inner(window)
                if isinstance(z, dict):
                    z = z["phase"] if "phase" in z else next(iter(z.values()))
                ang = torch.atan2(z[:, 1::2], z[:, 0::2])  # (B, 2): start, end
                return torch.remainder(ang / (2 * math.pi), 1.0)

        return _Wrap(net)


def onnx_friendly(module):
    """A copy of `module` in which every Table I encoder (gaitcast.training.models.encoder.Encoder)
    is re-expressed with Conv/MaxPool/BatchNormalization, the ops ONNX Runtime runs fastest and the
    TorchScript exporter can trace (the training side's polyphase ConvPool uses unfold, which it
    cannot). Same parameters, same arithmetic; export_models checks ONNX against the original."""
    import copy

    import torch
    import torch.nn.functional as F

    try:
        from gaitcast.training.models.encoder import Encoder, SLOPE
    except ImportError:  # no training side: nothing to re-express
        return module

    class _ConvEncoder(torch.nn.Module):
        def __init__(self, enc):
            super().__init__()
            self.enc = enc

        def forward(self, x):  # (B, C, L) -> (B, C*T2*16), flattened (channel, time, filter)
            e = self.enc
            B, C, L = x.shape
            h = (torch.matmul(e.spatial.weight, x) + e.spatial.bias[:, None]).reshape(B * C, 1, L)
            for block, bn in ((e.block1, e.bn1), (e.block2, e.bn2)):
                h = F.max_pool1d(F.conv1d(h, block.weight, block.bias), block.pool, block.pool)
                h = F.batch_norm(F.leaky_relu(h, SLOPE), bn.running_mean, bn.running_var, bn.weight, bn.bias,
                                 False, 0.0, bn.eps)
            return h.permute(0, 2, 1).reshape(B, -1)

    module = copy.deepcopy(module).eval()
    for name, child in list(module.named_modules()):
        if isinstance(child, Encoder):
            parent = module.get_submodule(name.rpartition(".")[0]) if "." in name else module
            setattr(parent, name.rpartition(".")[2], _ConvEncoder(child))
    return module


def export_onnx(module, channels: int, length: int, output_names) -> bytes:
    """Trace `module` (eval mode) for a (1, C, L) float32 `window` to ONNX bytes: opset 17, weights
    inside the file, fixed shapes, onnx.checker clean."""
    import warnings

    import onnx
    import torch

    module = onnx_friendly(module.eval())
    x = torch.zeros(1, channels, length)
    buf = io.BytesIO()
    mha = getattr(torch.backends, "mha", None)
    fastpath = mha.get_fastpath_enabled() if mha else None
    try:
        if mha:
            mha.set_fastpath_enabled(False)  # the fused encoder-layer kernel has no ONNX form
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
            torch.onnx.export(module, (x,), buf, dynamo=False, opset_version=OPSET, input_names=["window"],
                              output_names=list(output_names), do_constant_folding=True)
    except torch.onnx.errors.OnnxExporterError as e:
        first = str(e).splitlines()[0]
        raise BundleError(f"{type(module).__name__} cannot be exported to ONNX opset {OPSET}: {first}. "
                          "This model cannot run in the C++ runtime; export another model") from None
    finally:
        if mha:
            mha.set_fastpath_enabled(fastpath)
    data = buf.getvalue()
    model = onnx.load_from_string(data)
    onnx.checker.check_model(model, full_check=True)
    if any(t.data_location == onnx.TensorProto.EXTERNAL for t in model.graph.initializer):
        raise BundleError("exported model refers to external data; bundles hold self-contained files")
    return data


def onnx_vs_torch(module, onnx_bytes: bytes, windows: np.ndarray) -> float:
    """Largest |ONNX Runtime (Python) - torch| over all outputs for windows (N, C, L)."""
    import onnxruntime as ort
    import torch

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(onnx_bytes, so, providers=["CPUExecutionProvider"])
    worst = 0.0
    module = module.eval()
    with torch.no_grad():
        for w in np.asarray(windows, np.float32):
            ref = module(torch.from_numpy(w[None]))
            ref = ref if isinstance(ref, (tuple, list)) else (ref,)
            got = sess.run(None, {"window": w[None]})
            for r, g in zip(ref, got):
                worst = max(worst, float(np.max(np.abs(r.numpy() - g))))
    return worst


def _random_windows(n: int, channels: int, length: int, seed: int = 0) -> np.ndarray:
    # Rectified, z-scored sEMG is non-negative-ish with unit spread: |N(0,1)| - 0.8 covers it.
    rng = np.random.default_rng(seed)
    return (np.abs(rng.standard_normal((n, channels, length))) - 0.8).astype(np.float32)


def quantize_int8(onnx_bytes: bytes) -> bytes:
    """Dynamic int8 quantisation of the MatMul/Gemm weights (per output channel; activations are
    quantised per hop at run time). The Table I heads' first layers hold ~97 % of the weights and the
    hop is memory-bound on them, so this is where the latency goes (docs/bundle.md, "int8")."""
    import logging

    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    with tempfile.TemporaryDirectory() as d:
        src, dst = Path(d) / "fp32.onnx", Path(d) / "int8.onnx"
        src.write_bytes(onnx_bytes)
        level = logging.getLogger().level
        logging.getLogger().setLevel(logging.ERROR)  # its "consider pre-processing" notice
        try:
            quantize_dynamic(str(src), str(dst), weight_type=QuantType.QInt8, per_channel=True,
                             op_types_to_quantize=["MatMul", "Gemm"])
        finally:
            logging.getLogger().setLevel(level)
        data = dst.read_bytes()
    onnx.checker.check_model(onnx.load_from_string(data), full_check=True)
    return data


def export_models(out, *, model, channels, fs: float, window_length: int, stride: int, horizon: int,
                  design, mean, std, decoupled: bool, activation_filter: bool, timing=None, mask=None,
                  real_windows=None, safety=None, quality=None, provenance=None, overwrite=False,
                  n_random: int = 8, int8: bool = False) -> dict:
    """Trace `timing` ((1, C, L) -> phase (1, 2)) and `model` ((1, C, L) -> pattern, amplitude | angle)
    to ONNX, check ONNX Runtime against torch on random windows and on `real_windows` (N, C, L)
    (already mask-filtered windows are not needed: the model is checked on whatever it is given),
    and write the bundle. Returns the parity figures; raises BundleError when ONNX and torch differ
    by more than PARITY_TOL."""
    C, L = len(channels), int(window_length)
    names = ("pattern", "amplitude") if decoupled else ("angle",)
    model_bytes = export_onnx(model, C, L, names)
    timing_bytes = export_onnx(timing, C, L, ("phase",)) if timing is not None else None
    checks = {"random": _random_windows(n_random, C, L)}
    if real_windows is not None and len(real_windows):
        checks["real"] = np.asarray(real_windows, np.float32)
    parity = {}
    for kind, w in checks.items():
        parity[f"model_{kind}_max_abs"] = onnx_vs_torch(model, model_bytes, w)
        if timing_bytes is not None:
            parity[f"timing_{kind}_max_abs"] = onnx_vs_torch(timing, timing_bytes, w)
    bad = {k: v for k, v in parity.items() if not v <= PARITY_TOL}
    if bad:
        raise BundleError(f"ONNX Runtime and torch disagree beyond {PARITY_TOL:g}: {bad}; the export is not written")
    quant = None
    if int8:
        # The float32 export passed the gate above; the int8 one is an approximation of it, so its
        # deviation from torch is measured and recorded, not gated.
        model_bytes = quantize_int8(model_bytes)
        timing_bytes = quantize_int8(timing_bytes) if timing_bytes is not None else None
        quant = {"scheme": "int8 dynamic: MatMul/Gemm weights per output channel, activations per hop"}
        for kind, w in checks.items():
            quant[f"model_{kind}_max_abs_vs_torch"] = onnx_vs_torch(model, model_bytes, w)
            if timing_bytes is not None:
                quant[f"timing_{kind}_max_abs_vs_torch"] = onnx_vs_torch(timing, timing_bytes, w)
        parity["int8"] = quant
    write_bundle(out, channels=channels, fs=fs, window_length=L, stride=stride, horizon=horizon, design=design,
                 mean=mean, std=std, model_onnx=model_bytes, timing_onnx=timing_bytes, mask=mask,
                 decoupled=decoupled, activation_filter=activation_filter, safety=safety, quality=quality,
                 provenance={**(provenance or {}), "parity": parity}, overwrite=overwrite,
                 quantization=quant["scheme"] if quant else None)
    return parity


def real_windows(raw: np.ndarray, fs: float, design, mean, std, length: int, n: int = 8) -> np.ndarray:
    """n preprocessed (z-scored) windows (n, C, L) spread over a raw recording (n_samples, C)."""
    from gaitcast import dsp

    x = dsp.preprocess(np.asarray(raw, np.float32), design, np.asarray(mean), np.asarray(std))
    if len(x) < length:
        raise ConfigError(f"recording of {len(x)} samples is shorter than one window ({length})")
    ends = np.linspace(length - 1, len(x) - 1, n).astype(int)
    return np.stack([x[e - length + 1:e + 1].T for e in ends]).astype(np.float32)


def main_export_module(net):
    """The module traced as model.onnx for a trained network: the training side's GaitModelExport for
    Table I models (proposed, stcnn, adabn), an angle wrapper for the other baselines."""
    if any(hasattr(net, h) for h in ("pattern_head", "angle_head")):
        from gaitcast.training.models.proposed import GaitModelExport

        return GaitModelExport(net).eval()
    return _angle_export(net)


def _angle_export(net):
    """A baseline (LSTM, TCN, Transformer, ...) as model.onnx: window -> angle (1, 1) in degrees."""
    import torch

    class _AngleExport(torch.nn.Module):
        def __init__(self, inner):
            super().__init__()
            self.inner = inner

        def forward(self, window):
            out = self.inner(window)
            a = out["angle"] if isinstance(out, dict) else out
            if hasattr(self.inner, "target_std"):
                a = a * self.inner.target_std[0:1] + self.inner.target_mean[0:1]
            return a

    return _AngleExport(net).eval()


def export_run(run, out, *, safety=None, quality=None, overwrite=False, data_raw=None, int8: bool = False) -> dict:
    """Export a run folder written by gaitcast.training (`load_run`) to a bundle; see export_models.
    data_raw: raw (n, C) EMG at the run's rate for the 'real windows' parity check."""
    try:
        from gaitcast.training.run import load_run
    except ImportError as e:
        raise BundleError(f"cannot read trained runs: {e} (install gaitcast with the 'train' extra: torch)") from e

    r = load_run(run)
    L, S, H = r.spec.samples(r.fs)
    timing, _ = r.export_modules()
    model = main_export_module(r.model)
    decoupled = bool(getattr(r.model, "decouple", False))
    use_filter = r.uses_filter
    if use_filter and timing is None:
        raise BundleError(f"{run}: the variant uses the activation filter but the run has no timing predictor")
    mean, std = r.mean, r.std
    real = real_windows(data_raw, r.fs, r.design, mean, std, L) if data_raw is not None else None
    meta = json.loads((Path(run) / "run.json").read_text())
    prov = {"run": str(Path(run).resolve()), "config": r.config, "target": r.target,
            "data_fingerprint": meta.get("data_fingerprint"), "model": meta.get("model"), "steps": r.steps}
    return export_models(out, model=model, timing=timing if use_filter else None, channels=list(r.channels), fs=r.fs,
                         window_length=L, stride=S, horizon=H, design=r.design, mean=mean, std=std,
                         decoupled=decoupled, activation_filter=use_filter,
                         mask=r.mask_for(r.target) if use_filter else None, real_windows=real, safety=safety,
                         quality=quality, provenance=json.loads(json.dumps(prov, default=str)),
                         overwrite=overwrite, int8=int8)
