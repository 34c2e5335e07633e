"""A bundle's manifest: the one place a manifest is written (`write_bundle`, used by the export and the
test fixtures) and read back after the C++ runtime's own checks (`read_manifest`); docs/bundle.md.
No torch here: a board reads and verifies bundles with the runtime alone."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

import gaitcast
from gaitcast import _core, dsp
from gaitcast.errors import ConfigError
from gaitcast.limits import DEFAULT_LIMITS

SCHEMA_VERSION = 1


DEFAULT_SAFETY = {
    # The joint limits come from gaitcast.limits (their reasons are written there); bundles carry
    # them as data (override with `gaitcast export --min-angle/--max-angle/--max-rate`).
    **DEFAULT_LIMITS.to_manifest(), "hold_angle_deg": 0.0,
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

    def fill(tmp: Path) -> None:
        (tmp / "model.onnx").write_bytes(model_onnx)
        if timing_onnx is not None:
            (tmp / "timing.onnx").write_bytes(timing_onnx)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")

    return replace_bundle(out, overwrite, fill)


def replace_bundle(out, overwrite: bool, fill) -> Path:
    """Write a bundle folder atomically: `fill(tmp)` writes a temporary sibling, which is then renamed
    over `out`. Refuses to replace an existing folder without `overwrite`, or one that is not a bundle."""
    out = Path(out)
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
        fill(tmp)
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def read_manifest(bundle) -> dict:
    """The manifest of a bundle after the runtime's own checks (schema, fields, sizes, hashes)."""
    bundle = Path(bundle)
    _core.runtime.check_bundle(str(bundle))
    return json.loads((bundle / "manifest.json").read_text())


def _random_windows(n: int, channels: int, length: int, seed: int = 0) -> np.ndarray:
    # Rectified, z-scored sEMG is non-negative-ish with unit spread: |N(0,1)| - 0.8 covers it.
    rng = np.random.default_rng(seed)
    return (np.abs(rng.standard_normal((n, channels, length))) - 0.8).astype(np.float32)


def real_windows(raw: np.ndarray, fs: float, design, mean, std, length: int, n: int = 8) -> np.ndarray:
    """n preprocessed (z-scored) windows (n, C, L) spread over a raw recording (n_samples, C)."""
    x = dsp.preprocess(np.asarray(raw, np.float32), design, np.asarray(mean), np.asarray(std))
    if len(x) < length:
        raise ConfigError(f"recording of {len(x)} samples is shorter than one window ({length})")
    ends = np.linspace(length - 1, len(x) - 1, n).astype(int)
    return np.stack([x[e - length + 1:e + 1].T for e in ends]).astype(np.float32)

