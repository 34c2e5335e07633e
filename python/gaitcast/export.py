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


def _model_entry(name: str, data: bytes, outputs, prepack: bool = True) -> dict:
    # prepack_weights false: ONNX Runtime's weight prepacking off, which streams the float32 heads
    # faster at batch 1 (docs/bundle.md "Speed"); quantised ops (MatMulNBits) need it on.
    return {"file": name, "sha256": sha256_bytes(data), "size_bytes": len(data), "input": "window",
            "outputs": list(outputs), "prepack_weights": bool(prepack)}


def write_bundle(out, *, channels, fs: float, window_length: int, stride: int, horizon: int, design,
                 mean, std, model_onnx: bytes, decoupled: bool, activation_filter: bool,
                 timing_onnx: bytes | None = None, mask=None, safety: dict | None = None,
                 quality: dict | None = None, provenance: dict | None = None,
                 overwrite: bool = False, quantization: dict | None = None) -> Path:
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
            "timing": (_model_entry("timing.onnx", timing_onnx, ["phase"], quantization is not None)
                       if timing_onnx is not None else None),
            "model": _model_entry("model.onnx", model_onnx, model_outputs, quantization is not None),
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
    is re-expressed with ops the TorchScript exporter can trace (the training side's polyphase
    ConvPool uses unfold, which it cannot) and ONNX Runtime runs fast at batch 1: see
    `_PhaseWindowEncoder`. Same parameters; export_models checks ONNX against the original."""
    import copy

    try:
        from gaitcast.training.models.encoder import Encoder
    except ImportError:  # no training side: nothing to re-express
        return module

    module = copy.deepcopy(module).eval()
    for name, child in list(module.named_modules()):
        if isinstance(child, Encoder):
            parent = module.get_submodule(name.rpartition(".")[0]) if "." in name else module
            setattr(parent, name.rpartition(".")[2], _phase_window_encoder(child))
    return module


def _phase_window_encoder(enc):
    """The encoder as Slice/Concat + MatMul + ReduceMax + LeakyRelu, channels-last.

    Each conv (kernel K) + max-pool (P/P) pair is one MatMul: pooled output j needs the P + K - 1
    samples from P*j, i.e. R = ceil((P+K-1)/P) consecutive rows of the input viewed as (T/P, P*F_in);
    the weight has one column block per pool phase r (the kernel shifted by r) and a last row holding
    the bias (the window gets a ones column), and ReduceMax over the phases is the pool. LeakyReLU is
    monotonic, so it commutes with the max. BN1 is affine per filter and block 2 is linear, so it is
    folded into block 2's weights (float64, then float32); BN2 is a Mul/Add by full-size (T2, 16)
    constants. Measured against Conv -> MaxPool -> LeakyRelu -> BatchNormalization with ONNX Runtime
    1.32, one thread, 8 x 1200: 253 us instead of 314 us per encoder (docs/bundle.md, "Speed");
    the elementwise ops are arranged so no broadcast has a 16-wide inner span (ORT's slow path)."""
    import torch
    import torch.nn.functional as F

    from gaitcast.training.models.encoder import SLOPE

    class _PhaseWindowEncoder(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.enc, self.meta = enc, []
            bn1 = enc.bn1
            a1 = (bn1.weight / torch.sqrt(bn1.running_var + bn1.eps)).detach().double()
            c1 = bn1.bias.detach().double() - bn1.running_mean.detach().double() * a1
            t = enc.length
            for i, block in enumerate((enc.block1, enc.block2)):
                W = block.weight.detach().double()  # (O, I, K), nn.Conv1d layout
                O, I, K = W.shape
                P = block.pool
                R = -(-(P + K - 1) // P)
                J = (t - K + 1) // P
                Wp = torch.zeros(R * P, I, P, O, dtype=torch.float64)  # rows (tap, in), cols (phase, out)
                for r in range(P):
                    Wp[r:r + K, :, r, :] = W.permute(2, 1, 0)
                b = block.bias.detach().double()[None].repeat(P, 1)
                if i == 1:
                    b = b + torch.einsum("miro,i->ro", Wp, c1)
                    Wp = Wp * a1[None, :, None, None]
                self.register_buffer(f"w{i}", torch.cat([Wp.reshape(R * P * I, P * O), b.reshape(1, -1)]).float())
                self.register_buffer(f"ones{i}", torch.ones(enc.channels, J, 1))
                self.meta.append((P, R, O, J))
                t = J
            bn2 = enc.bn2
            a2 = (bn2.weight / torch.sqrt(bn2.running_var + bn2.eps)).detach()
            self.register_buffer("a2", a2[None].repeat(t, 1).float().contiguous())
            self.register_buffer("c2", (bn2.bias.detach() - bn2.running_mean * a2)[None].repeat(t, 1).float().contiguous())

        def forward(self, x):  # (B, C, L) -> (B, C*T2*16), flattened (channel, time, filter)
            e = self.enc
            B, C, L = x.shape
            x2 = x.reshape(C, L) if B == 1 else x  # 2-D MatMul: ORT's broadcasting one allocates 7 blocks more per run
            h = (torch.matmul(e.spatial.weight, x2) + e.spatial.bias[:, None]).reshape(B * C, L, 1)
            for i, (P, R, O, J) in enumerate(self.meta):
                N, T, Fi = h.shape
                rows = (J + R - 1) * P
                if rows != T:
                    h = F.pad(h, (0, 0, 0, rows - T)) if rows > T else h[:, :rows]
                g = h.reshape(N, J + R - 1, P * Fi)
                ones = getattr(self, f"ones{i}")
                ones = ones if B == 1 else ones.repeat(B, 1, 1)  # batch 1 (the bundle): a constant
                win = torch.cat([g[:, r:r + J] for r in range(R)] + [ones], dim=2)
                z = torch.matmul(win, getattr(self, f"w{i}")).reshape(N, J, P, O).amax(dim=2)
                h = F.leaky_relu(z, SLOPE)
            return (h * self.a2 + self.c2).reshape(B, -1)

    return _PhaseWindowEncoder()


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


def export_models(out, *, model, channels, fs: float, window_length: int, stride: int, horizon: int,
                  design, mean, std, decoupled: bool, activation_filter: bool, timing=None, mask=None,
                  real_windows=None, safety=None, quality=None, provenance=None, overwrite=False,
                  n_random: int = 8, int8: bool = False, quantize: str = "none", accuracy_recording=None) -> dict:
    """Trace `timing` ((1, C, L) -> phase (1, 2)) and `model` ((1, C, L) -> pattern, amplitude | angle)
    to ONNX, check ONNX Runtime against torch on random windows and on `real_windows` (N, C, L)
    (already mask-filtered windows are not needed: the model is checked on whatever it is given),
    and write the bundle. Returns the parity figures; raises BundleError when ONNX and torch differ
    by more than PARITY_TOL.

    quantize: 'none', 'int8' or 'w8' (gaitcast.quantize; `int8=True` is 'int8'). The float32 export
    is gated first; the quantised one is an approximation of it, so its deviation from torch is
    measured and recorded, not gated, and with `accuracy_recording` (a Recording with the true angle
    at the bundle's channels and rate) so is its accuracy cost against float32 (RMSE, C++ runtime)."""
    from gaitcast.quantize import SCHEMES, accuracy_cost, check_kind, quantize as quantize_bytes

    qkind = check_kind("int8" if int8 and quantize == "none" else quantize)
    if int8 and qkind != "int8":
        raise ConfigError(f"int8=True and quantize={quantize!r} ask for two schemes; pass one")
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

    def write(dst, mb, tb, q, over):
        write_bundle(dst, channels=channels, fs=fs, window_length=L, stride=stride, horizon=horizon, design=design,
                     mean=mean, std=std, model_onnx=mb, timing_onnx=tb, mask=mask, decoupled=decoupled,
                     activation_filter=activation_filter, safety=safety, quality=quality,
                     provenance={**(provenance or {}), "parity": parity}, overwrite=over, quantization=q)

    if qkind != "none":
        q_model = quantize_bytes(model_bytes, qkind)
        q_timing = quantize_bytes(timing_bytes, qkind) if timing_bytes is not None else None
        quant = {"kind": qkind, "scheme": SCHEMES[qkind]}
        for name, w in checks.items():
            quant[f"model_{name}_max_abs_vs_torch"] = onnx_vs_torch(model, q_model, w)
            if q_timing is not None:
                quant[f"timing_{name}_max_abs_vs_torch"] = onnx_vs_torch(timing, q_timing, w)
        if accuracy_recording is not None:
            with tempfile.TemporaryDirectory() as d:
                write(Path(d) / "fp32", model_bytes, timing_bytes, None, False)
                write(Path(d) / "q", q_model, q_timing, dict(quant), False)
                quant["accuracy"] = accuracy_cost(Path(d) / "fp32", Path(d) / "q", accuracy_recording)
        parity[qkind] = quant
        model_bytes, timing_bytes = q_model, q_timing
    write(out, model_bytes, timing_bytes, quant, overwrite)
    return parity


def quantize_int8(onnx_bytes: bytes) -> bytes:
    """Kept for callers of the first API: gaitcast.quantize.quantize_int8."""
    from gaitcast.quantize import quantize_int8 as q

    return q(onnx_bytes)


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


def export_run(run, out, *, safety=None, quality=None, overwrite=False, data_raw=None, int8: bool = False,
               quantize: str = "none", accuracy_recording=None, choice: dict | None = None) -> dict:
    """Export a run folder written by gaitcast.training (`load_run`) to a bundle; see export_models.
    data_raw: raw (n, C) EMG at the run's rate for the 'real windows' parity check.
    quantize 'auto': the precision measured on this machine (gaitcast.bundle_choice.export_auto;
    `choice` = its budget_deg / candidates / hops / log, `accuracy_recording` a Recording or a list)."""
    if quantize == "auto":
        from gaitcast.bundle_choice import export_auto

        recs = accuracy_recording if isinstance(accuracy_recording, (list, tuple)) else \
            [accuracy_recording] if accuracy_recording is not None else []
        return export_auto(lambda kind, dst: export_run(run, dst, safety=safety, quality=quality, data_raw=data_raw,
                                                        quantize=kind, accuracy_recording=recs[0] if recs else None),
                           out, recs, overwrite=overwrite, **(choice or {}))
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
                         overwrite=overwrite, int8=int8, quantize=quantize,
                         accuracy_recording=accuracy_recording)
