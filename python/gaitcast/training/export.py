"""Export a trained run to a bundle (docs/bundle.md): trace the torch modules to ONNX and check ONNX
Runtime against torch.

`export_onnx` traces a torch module to one self-contained, checker-clean ONNX file (opset 17);
`export_run` does it for a run trained by gaitcast.training, checks ONNX Runtime against torch on
random and real windows (<= 1e-4) and writes the bundle with gaitcast.bundle.manifest.write_bundle.
"""
from __future__ import annotations

import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from gaitcast.bundle.choice import export_auto
from gaitcast.bundle.manifest import DEFAULT_QUALITY, DEFAULT_SAFETY, _random_windows, read_manifest, \
    real_windows, sha256_bytes, write_bundle
from gaitcast.errors import BundleError, ConfigError
from gaitcast.bundle.quantize import (
    SCHEMES,
    accuracy_cost,
    check_kind,
    quantize as quantize_bytes,
    quantize_int8 as q,
)
from gaitcast.training.models.encoder import SLOPE
from gaitcast.training.models.proposed import GaitModelExport
from gaitcast.training.models.encoder import Encoder
from gaitcast.training.run_folder import load_run
import copy
import functools
import warnings
from dataclasses import dataclass

__all__ = ["DEFAULT_QUALITY", "DEFAULT_SAFETY", "read_manifest", "real_windows", "sha256_bytes", "write_bundle",
           "export_onnx", "export_models", "export_run", "onnx_vs_torch", "main_export_module", "torch_functions"]

OPSET = 17


PARITY_TOL = 1e-4


class PhaseFromCircle:
    """Wraps a timing predictor that outputs (B, 4) = [cos, sin] of the start and end phase into one
    that outputs (B, 2) phases in [0, 1) (atan2 inside the traced graph)."""

    def __new__(cls, net):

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
    import onnx  # deferred: onnx (export and quantisation only)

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
    import onnxruntime as ort  # deferred: onnxruntime's Python API (checks only; the runtime loads the library itself)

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


def export_models(out, *, model, channels, fs: float, window_length: int, stride: int, horizon: int,
                  design, mean, std, decoupled: bool, activation_filter: bool, timing=None, mask=None,
                  real_windows=None, safety=None, quality=None, provenance=None, overwrite=False,
                  n_random: int = 8, int8: bool = False, quantize: str = "none", accuracy_recording=None) -> dict:
    """Trace `timing` ((1, C, L) -> phase (1, 2)) and `model` ((1, C, L) -> pattern, amplitude | angle)
    to ONNX, check ONNX Runtime against torch on random windows and on `real_windows` (N, C, L)
    (already mask-filtered windows are not needed: the model is checked on whatever it is given),
    and write the bundle. Returns the parity figures; raises BundleError when ONNX and torch differ
    by more than PARITY_TOL.

    quantize: 'none', 'int8', 'w8' or 'w8c' (gaitcast.bundle.quantize; `int8=True` is 'int8'). The float32
    export is gated first; the quantised one is an approximation of it, so its deviation from torch is
    measured and recorded, not gated, and with `accuracy_recording` (a Recording with the true angle
    at the bundle's channels and rate) so is its accuracy cost against float32 (RMSE, C++ runtime)."""
    qkind = check_kind("int8" if int8 and quantize == "none" else quantize)
    if int8 and qkind != "int8":
        raise ConfigError(f"int8=True and quantize={quantize!r} ask for two schemes; pass one")
    traced = trace_models(model=model, timing=timing, real_windows=real_windows, n_random=n_random,
                          channels=channels, fs=fs, window_length=window_length, stride=stride, horizon=horizon,
                          design=design, mean=mean, std=std, mask=mask, decoupled=decoupled,
                          activation_filter=activation_filter, safety=safety, quality=quality, provenance=provenance)
    return write_traced(traced, out, qkind, accuracy_recording=accuracy_recording, overwrite=overwrite)


@dataclass
class TracedModels:
    """The float32 ONNX files of one export, already checked against torch, and what the bundle needs
    besides them: one trace serves every precision a bundle is written in (the `auto` choice)."""
    model: torch.nn.Module
    timing: torch.nn.Module | None
    model_bytes: bytes
    timing_bytes: bytes | None
    checks: dict
    parity: dict
    bundle: dict           # write_bundle's other keyword arguments


def trace_models(*, model, timing=None, real_windows=None, n_random: int = 8, **bundle) -> TracedModels:
    """Trace both networks and gate them against torch (PARITY_TOL). `bundle`: write_bundle's keyword
    arguments besides the ONNX files (channels, fs, window_length, ..., provenance)."""
    C, L, decoupled = len(bundle["channels"]), int(bundle["window_length"]), bool(bundle["decoupled"])
    bundle["window_length"] = L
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
    return TracedModels(model, timing, model_bytes, timing_bytes, checks, parity, bundle)


def write_traced(t: TracedModels, out, qkind: str = "none", *, accuracy_recording=None, overwrite=False) -> dict:
    """Write the bundle of a traced export in precision `qkind`; returns its parity figures."""
    qkind = check_kind(qkind)
    parity, quant = dict(t.parity), None

    def write(dst, mb, tb, q, over):
        write_bundle(dst, **{**t.bundle, "provenance": {**(t.bundle.get("provenance") or {}), "parity": parity}},
                     model_onnx=mb, timing_onnx=tb, overwrite=over, quantization=q)

    model_bytes, timing_bytes = t.model_bytes, t.timing_bytes
    if qkind != "none":
        q_model = quantize_bytes(model_bytes, qkind)
        q_timing = quantize_bytes(timing_bytes, qkind) if timing_bytes is not None else None
        quant = {"kind": qkind, "scheme": SCHEMES[qkind]}
        for name, w in t.checks.items():
            quant[f"model_{name}_max_abs_vs_torch"] = onnx_vs_torch(t.model, q_model, w)
            if q_timing is not None:
                quant[f"timing_{name}_max_abs_vs_torch"] = onnx_vs_torch(t.timing, q_timing, w)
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
    """Kept for callers of the first API: gaitcast.bundle.quantize.quantize_int8."""
    return q(onnx_bytes)


def main_export_module(net):
    """The module traced as model.onnx for a trained network: the training side's GaitModelExport for
    Table I models (proposed, stcnn, adabn), an angle wrapper for the other baselines."""
    if any(hasattr(net, h) for h in ("pattern_head", "angle_head")):

        return GaitModelExport(net).eval()
    return _angle_export(net)


def _angle_export(net):
    """A baseline (LSTM, TCN, Transformer, ...) as model.onnx: window -> angle (1, 1) in degrees."""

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
    quantize 'auto': the precision measured on this machine (gaitcast.bundle.choice.export_auto;
    `choice` = its budget_deg / candidates / hops / log, `accuracy_recording` a Recording or a list)."""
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
    args = dict(model=model, timing=timing if use_filter else None, channels=list(r.channels), fs=r.fs,
                window_length=L, stride=S, horizon=H, design=r.design, mean=mean, std=std,
                decoupled=decoupled, activation_filter=use_filter,
                mask=r.mask_for(r.target) if use_filter else None, real_windows=real, safety=safety,
                quality=quality, provenance=json.loads(json.dumps(prov, default=str)))
    if quantize != "auto":
        return export_models(out, **args, overwrite=overwrite, int8=int8, quantize=quantize,
                             accuracy_recording=accuracy_recording)
    recs = accuracy_recording if isinstance(accuracy_recording, (list, tuple)) else \
        [accuracy_recording] if accuracy_recording is not None else []
    # One trace for every candidate, made on the first candidate (after export_auto has checked its
    # arguments); export_auto measures the candidates' accuracy itself.
    trace_once = functools.cache(lambda: trace_models(**args))
    return export_auto(lambda kind, dst: write_traced(trace_once(), dst, kind), out, recs, overwrite=overwrite,
                       **(choice or {}))


def torch_functions(timing, model, decoupled: bool):
    """run_timing / run_model over torch modules: timing (B, C, L) -> (B, 2) phases (e.g. the
    training side's TimingExport), model (B, C, L) -> (pattern, amplitude) or angle (GaitModelExport)."""
    timing = timing.eval() if timing is not None else None
    model = model.eval()

    def run_timing(win):
        with torch.no_grad():
            return timing(torch.from_numpy(np.ascontiguousarray(win))).numpy()

    def run_model(inp):
        with torch.no_grad():
            out = model(torch.from_numpy(np.ascontiguousarray(inp, np.float32)))
        if decoupled:
            g, amp = out
            return {"pattern": g.numpy(), "amplitude": amp.numpy()}
        return {"angle": (out[0] if isinstance(out, (tuple, list)) else out).numpy()}

    return run_timing, run_model
