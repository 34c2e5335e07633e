"""Writes the runtime's test fixtures in tests/runtime/data/: two small bundles built with
onnx.helper (`decoupled`: timing predictor + activation filter + pattern/amplitude model; `direct`:
one angle output, no timing model), a raw recording (recording.csv) and, for each bundle, the
predictions of the offline Python pipeline (gaitcast.predict with onnxruntime from Python and the
training side's mask slice) that the C++ runtime must reproduce (cpp/tests/test_runtime.cpp,
tests/runtime/). Rerun after changing it:  .venv/bin/python tests/runtime/make_runtime_bundles.py
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

import gaitcast  # noqa: F401  (telemetry off before onnxruntime loads)
import onnx
from onnx import TensorProto, helper, numpy_helper

from gaitcast import dsp
from gaitcast.bundle.manifest import write_bundle
from gaitcast.predict import FIELDS, offline_predict, onnx_functions

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
CHANNELS = ["RF", "VL", "BF"]
FS, L, S, H = 500.0, 100, 25, 25  # 0.2 s windows every 50 ms, 50 ms ahead
C = len(CHANNELS)


def _model(nodes, inputs, outputs, inits, name):
    g = helper.make_graph(nodes, name, inputs, outputs, initializer=inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    m.ir_version = 8
    onnx.checker.check_model(m, full_check=True)
    return m.SerializeToString()


def window_input():
    return [helper.make_tensor_value_info("window", TensorProto.FLOAT, [1, C, L])]


def timing_model(rng) -> bytes:
    # phase = frac of a smooth function of the window's per-channel mean and energy, so the phases
    # move from hop to hop and sometimes wrap (end < start).
    w = rng.standard_normal((2 * C, 2)).astype(np.float32) * 0.6
    b = np.array([0.1, 0.7], np.float32)
    nodes = [
        helper.make_node("ReduceMean", ["window"], ["m"], axes=[2], keepdims=0),
        helper.make_node("Mul", ["window", "window"], ["sq"]),
        helper.make_node("ReduceMean", ["sq"], ["e"], axes=[2], keepdims=0),
        helper.make_node("Concat", ["m", "e"], ["f"], axis=1),
        helper.make_node("MatMul", ["f", "w"], ["z0"]),
        helper.make_node("Add", ["z0", "b"], ["z"]),
        helper.make_node("Sigmoid", ["z"], ["s"]),
        helper.make_node("Mul", ["s", "three"], ["s3"]),
        helper.make_node("Floor", ["s3"], ["fl"]),
        helper.make_node("Sub", ["s3", "fl"], ["phase"]),
    ]
    inits = [numpy_helper.from_array(w, "w"), numpy_helper.from_array(b, "b"),
             numpy_helper.from_array(np.array(3.0, np.float32), "three")]
    return _model(nodes, window_input(), [helper.make_tensor_value_info("phase", TensorProto.FLOAT, [1, 2])],
                  inits, "timing")


def main_model(rng, decoupled: bool) -> bytes:
    k = 3 if decoupled else 1
    w1 = (rng.standard_normal((C * L, 8)) / np.sqrt(C * L)).astype(np.float32)
    w2 = rng.standard_normal((8, k)).astype(np.float32)
    if decoupled:
        w2 *= np.array([0.3, 4.0, 5.0], np.float32)
        b2 = np.array([0.5, 30.0, 20.0], np.float32)  # G ~ 0.5, mu ~ 30 deg, sigma ~ 20 deg
    else:
        w2 *= 12.0
        b2 = np.array([35.0], np.float32)
    nodes = [
        helper.make_node("Flatten", ["window"], ["x"], axis=1),
        helper.make_node("MatMul", ["x", "w1"], ["h0"]),
        helper.make_node("Tanh", ["h0"], ["h"]),
        helper.make_node("MatMul", ["h", "w2"], ["y0"]),
        helper.make_node("Add", ["y0", "b2"], ["y"]),
    ]
    inits = [numpy_helper.from_array(w1, "w1"), numpy_helper.from_array(w2, "w2"), numpy_helper.from_array(b2, "b2")]
    if decoupled:
        nodes.append(helper.make_node("Split", ["y", "split"], ["pattern", "amplitude"], axis=1))
        inits.append(numpy_helper.from_array(np.array([1, 2], np.int64), "split"))
        outs = [helper.make_tensor_value_info("pattern", TensorProto.FLOAT, [1, 1]),
                helper.make_tensor_value_info("amplitude", TensorProto.FLOAT, [1, 2])]
    else:
        nodes.append(helper.make_node("Identity", ["y"], ["angle"]))
        outs = [helper.make_tensor_value_info("angle", TensorProto.FLOAT, [1, 1])]
    return _model(nodes, window_input(), outs, inits, "model")


def recording(rng, n: int) -> np.ndarray:
    # Bursts of band-limited noise modulated at a 1 Hz "gait" rate, different per channel.
    t = np.arange(n) / FS
    env = 0.2 + np.clip(np.sin(2 * np.pi * 1.0 * t[:, None] + np.array([0.0, 1.0, 2.5])), 0, None)
    return (env * rng.standard_normal((n, C)) * 50e-6).astype(np.float32)


def mask_curve(bins: int = 50) -> np.ndarray:
    p = (np.arange(bins) + 0.5) / bins
    return np.clip(np.stack([np.sin(2 * np.pi * (p + k / 3)) for k in range(C)], axis=1), 0, None) * 0.9 + 0.05


def write_expected(path: Path, res: dict) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([*FIELDS, "raw_angle_deg"])
        for i in range(len(res["sample_index"])):
            w.writerow([int(res["sample_index"][i])] + [f"{float(res[k][i]):.9g}" for k in FIELDS[1:-1]]
                       + [int(res["flags"][i]), f"{float(res['raw_angle_deg'][i]):.9g}"])


def main() -> None:
    rng = np.random.default_rng(2307)
    raw = recording(rng, 1500)
    design = dsp.design_chain(FS, band=(20.0, 200.0), order=4, notch_hz=50.0)
    mean, std = dsp.calibrate(raw, design, settle_s=0.2)
    DATA.mkdir(exist_ok=True)
    with open(DATA / "recording.csv", "w") as f:
        f.write(",".join(CHANNELS) + "\n")
        for row in raw:
            f.write(",".join(f"{v:.9g}" for v in row) + "\n")
    raw = np.loadtxt(DATA / "recording.csv", delimiter=",", skiprows=1, dtype=np.float32)  # what readers see
    common = dict(channels=CHANNELS, fs=FS, window_length=L, stride=S, horizon=H, design=design, mean=mean, std=std,
                  safety={"min_angle_deg": 0.0, "max_angle_deg": 70.0, "max_rate_deg_s": 600.0},
                  provenance={"run": "tests/runtime/make_runtime_bundles.py", "data_fingerprint": "synthetic"},
                  overwrite=True)
    write_bundle(DATA / "decoupled", timing_onnx=timing_model(rng), model_onnx=main_model(rng, True), mask=mask_curve(),
                 decoupled=True, activation_filter=True, **common)
    write_bundle(DATA / "direct", model_onnx=main_model(rng, False), decoupled=False, activation_filter=False, **common)
    import json

    for name in ("decoupled", "direct"):
        man = json.loads((DATA / name / "manifest.json").read_text())
        res = offline_predict(man, raw, *onnx_functions(DATA / name))
        write_expected(DATA / f"expected_{name}.csv", res)
        fl = res["flags"]
        print(f"{name}: {len(fl)} predictions, {int((fl & 1).astype(bool).sum())} clamped, "
              f"{int((fl & 2).astype(bool).sum())} rate limited")


if __name__ == "__main__":
    main()
