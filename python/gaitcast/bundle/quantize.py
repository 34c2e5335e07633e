"""Quantised bundles (`gaitcast export --quantize int8|w8`, docs/bundle.md "Quantised bundles").

The hop is bound by reading the fully connected heads' weights (three 6016 -> 500 layers, 36 MB of
float32 for 8 x 1200); storing them in 8 bits reads a quarter of the bytes.

- `w8`: weight-only 8-bit, block-wise: each Gemm/MatMul with a large constant weight becomes ONNX
  Runtime's `com.microsoft.MatMulNBits` (bits 8, blocks of 128 along K, one float scale per block,
  symmetric, zero point 128) with accuracy_level 4: the activation row is quantised to int8 per block
  at run time and the products run on int8 dot-product instructions (VNNI). Level 1 (float32
  compute) dequantises the whole weight every run: measured 10x slower with ORT 1.32, so not used.
  Everything else (encoders, small layers, phase arithmetic) stays float32.
- `int8`: onnxruntime.quantization.quantize_dynamic: MatMul/Gemm weights int8 per output channel,
  activations quantised per tensor per hop (DynamicQuantizeLinear + MatMulInteger).
"""
from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np

from gaitcast.errors import ConfigError
from gaitcast.predict import recording_for_bundle, runtime_predict
import json

KINDS = ("none", "int8", "w8", "w8c")
W8_BLOCK = 128
W8_ACCURACY_LEVEL = 4
W8_MIN_ELEMENTS = 65536  # smaller weights stay float32: reading them costs nothing next to the heads
W8C_WEIGHT_MAX = 127  # int8 weights of w8c; 63 (7 bits) avoids AVX2 vpmaddubsw saturation (docs/bundle.md)

SCHEMES = {
    "int8": "int8 dynamic: MatMul/Gemm weights int8 per output channel, activations int8 per tensor per hop",
    "w8": (f"w8: MatMul/Gemm weights with >= {W8_MIN_ELEMENTS} elements as com.microsoft.MatMulNBits, "
           f"8 bits, blocks of {W8_BLOCK} along K, symmetric (zero point 128), float32 scale per block, "
           f"accuracy_level {W8_ACCURACY_LEVEL} (activations int8 per block at run time); rest float32"),
    "w8c": (f"w8c: MatMul/Gemm weights with >= {W8_MIN_ELEMENTS} elements as com.microsoft.DynamicQuantizeMatMul, "
            f"int8 symmetric per output channel (|q| <= {W8C_WEIGHT_MAX}), float32 scale per channel, activations "
            "uint8 per tensor per hop (MLAS int8 GEMM); rest float32"),
}


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ConfigError(f"unknown quantisation {kind!r}; choose one of {', '.join(KINDS)}")
    return kind


def quantize(onnx_bytes: bytes, kind: str) -> bytes:
    """The model quantised by scheme `kind` ('int8' or 'w8'; 'none' returns it unchanged)."""
    check_kind(kind)
    if kind == "none":
        return onnx_bytes
    return {"int8": quantize_int8, "w8": quantize_w8, "w8c": quantize_w8c}[kind](onnx_bytes)


def quantize_int8(onnx_bytes: bytes) -> bytes:
    """Dynamic int8 quantisation of the MatMul/Gemm weights (per output channel; activations are
    quantised per hop at run time)."""
    import onnx  # deferred: onnx (export and quantisation only)
    from onnxruntime.quantization import QuantType, quantize_dynamic  # deferred: onnxruntime's Python API (checks only; the runtime loads the library itself)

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


def _blockwise_q8(w_nk: np.ndarray, block: int):
    """(N, K) float -> uint8 (N, K/block, block) around 128 and float32 scales (N, K/block)."""
    N, K = w_nk.shape
    kb = -(-K // block)
    wp = np.zeros((N, kb * block), np.float64)
    wp[:, :K] = w_nk
    wb = wp.reshape(N, kb, block)
    scale = np.abs(wb).max(-1) / 127.0
    scale[scale == 0] = 1.0
    q = np.clip(np.rint(wb / scale[..., None]), -128, 127) + 128
    return q.astype(np.uint8), scale.astype(np.float32)


def _blockwise_q4(w_nk: np.ndarray, block: int):
    """(N, K) float -> MatMulNBits 4-bit blobs uint8 (N, K/block, block/2) (low nibble first) around 8
    and float32 scales (N, K/block). Only for experiments/head_forms.py: 4 bits cost too much accuracy."""
    N, K = w_nk.shape
    kb = -(-K // block)
    wp = np.zeros((N, kb * block), np.float64)
    wp[:, :K] = w_nk
    wb = wp.reshape(N, kb, block)
    scale = np.abs(wb).max(-1) / 7.0
    scale[scale == 0] = 1.0
    q = (np.clip(np.rint(wb / scale[..., None]), -8, 7) + 8).astype(np.uint8)
    return (q[..., 0::2] | (q[..., 1::2] << 4)).astype(np.uint8), scale.astype(np.float32)


def per_channel_s8(w_kn: np.ndarray, weight_max: int = 127):
    """(K, N) float -> int8 (K, N) symmetric per output column (|q| <= weight_max) and float32
    scales (N,)."""
    w = np.asarray(w_kn, np.float64)
    scale = np.abs(w).max(0) / float(weight_max)
    scale[scale == 0] = 1.0
    return np.clip(np.rint(w / scale), -weight_max, weight_max).astype(np.int8), scale.astype(np.float32)


def _weight_nk(node, inits):
    """(N, K) weight of a Gemm/MatMul whose weight is a constant, or None when the node is not a
    plain x @ W (+ b) that MatMulNBits expresses."""
    from onnx import helper, numpy_helper  # deferred: onnx (export and quantisation only)

    if len(node.input) < 2 or node.input[1] not in inits:
        return None
    w = numpy_helper.to_array(inits[node.input[1]])
    if w.ndim != 2 or w.size < W8_MIN_ELEMENTS:
        return None
    if node.op_type == "MatMul":
        return w.T
    at = {a.name: helper.get_attribute_value(a) for a in node.attribute}
    if at.get("transA", 0) or at.get("alpha", 1.0) != 1.0 or at.get("beta", 1.0) != 1.0:
        return None
    return w if at.get("transB", 0) else w.T


def _rewrite_heads(onnx_bytes: bytes, suffix: str, bias_slot: int, replace) -> bytes:
    """Every Gemm/MatMul with a large constant weight (N, K) replaced by one com.microsoft node:
    `replace(w, base, add)` adds its initializers with `add(array, name)` and returns (op_type, the
    inputs after the activation, attributes); a bias of N values is folded in as input `bias_slot` positions after those inputs,
    any other bias stays as an Add after the node. The w8 and w8c forms share this."""
    import onnx  # deferred: onnx (export and quantisation only)
    from onnx import helper, numpy_helper  # deferred: onnx (export and quantisation only)

    m = onnx.load_from_string(onnx_bytes)
    g = m.graph
    inits = {t.name: t for t in g.initializer}

    def add(array, name: str) -> str:
        g.initializer.append(numpy_helper.from_array(array, name))
        return name

    nodes, dropped, done = [], set(), 0
    for n in g.node:
        w = _weight_nk(n, inits) if n.op_type in ("Gemm", "MatMul") else None
        if w is None:
            nodes.append(n)
            continue
        N = w.shape[0]
        base = n.input[1]
        op, weights, attrs = replace(w, base, add)
        ins = [n.input[0], *weights]
        bias = n.input[2] if n.op_type == "Gemm" and len(n.input) > 2 and n.input[2] else None
        if bias is not None and bias in inits and numpy_helper.to_array(inits[bias]).size == N:
            b = numpy_helper.to_array(inits[bias]).reshape(N).astype(np.float32)
            ins = ins + [""] * bias_slot + [add(b, f"{base}_{suffix}_bias")]
            bias = None
        out = n.output[0]
        mm_out = f"{out}_{suffix}_mm" if bias is not None else out
        nodes.append(helper.make_node(op, ins, [mm_out], domain="com.microsoft",
                                      name=f"{n.name or base}_{suffix}", **attrs))
        if bias is not None:
            nodes.append(helper.make_node("Add", [mm_out, bias], [out], name=f"{n.name or base}_{suffix}_bias"))
        dropped.add(n.input[1])
        if n.op_type == "Gemm" and len(n.input) > 2:
            dropped.add(n.input[2])
        done += 1
    if not done:
        raise ConfigError(f"no MatMul/Gemm with a constant weight of >= {W8_MIN_ELEMENTS} elements to quantise "
                          f"({suffix} targets the fully connected heads); export with --quantize none")
    del g.node[:]
    g.node.extend(nodes)
    still_used = {i for nd in nodes for i in nd.input} | {o.name for o in g.output}
    keep = [t for t in g.initializer if t.name not in dropped or t.name in still_used]
    del g.initializer[:]
    g.initializer.extend(keep)
    if not any(o.domain == "com.microsoft" for o in m.opset_import):
        m.opset_import.append(helper.make_opsetid("com.microsoft", 1))
    data = m.SerializeToString()
    onnx.checker.check_model(onnx.load_from_string(data), full_check=True)
    return data


def quantize_w8c(onnx_bytes: bytes, weight_max: int = W8C_WEIGHT_MAX) -> bytes:
    """Every Gemm/MatMul with a large constant weight as com.microsoft.DynamicQuantizeMatMul: int8
    weights symmetric per output channel (|q| <= weight_max), the activation row quantised to uint8
    per tensor at run time, MLAS's int8 GEMM (the kernels int8 bundles use); the rest float32."""
    def replace(w, base, add):
        q, scale = per_channel_s8(w.T, weight_max)
        ins = [add(q, base + "_w8c"), add(scale, base + "_w8c_scales"),
               add(np.zeros(w.shape[0], np.int8), base + "_w8c_zero")]
        return "DynamicQuantizeMatMul", ins, {}

    return _rewrite_heads(onnx_bytes, "w8c", 0, replace)


def quantize_w8(onnx_bytes: bytes, block: int = W8_BLOCK, accuracy_level: int = W8_ACCURACY_LEVEL) -> bytes:
    """Every Gemm/MatMul with a large constant weight as MatMulNBits (8 bits, see the module doc)."""
    def replace(w, base, add):
        N, K = w.shape
        q, scale = _blockwise_q8(w.astype(np.float64), block)
        ins = [add(q, base + "_w8"), add(scale, base + "_w8_scales")]
        return "MatMulNBits", ins, {"K": K, "N": N, "bits": 8, "block_size": block, "accuracy_level": accuracy_level}

    # Inputs 3, 4 of MatMulNBits (zero points, g_idx) are absent; 5 is the bias.
    return _rewrite_heads(onnx_bytes, "w8", 2, replace)


def weight_bytes(onnx_path) -> int:
    """Bytes of the constant tensors (weights) of an ONNX file: what a batch-1 run reads."""
    return weight_bytes_of(Path(onnx_path).read_bytes())


def weight_bytes_of(onnx_bytes: bytes) -> int:
    """weight_bytes of a serialised model."""
    import onnx  # deferred: onnx (export and quantisation only)
    from onnx import numpy_helper  # deferred: onnx (export and quantisation only)

    m = onnx.load_from_string(onnx_bytes)
    return int(sum(len(t.raw_data) if t.raw_data else numpy_helper.to_array(t).nbytes for t in m.graph.initializer))


def accuracy_cost(fp32_bundle, quant_bundle, rec) -> dict:
    """RMSE of the float32 and the quantised bundle's raw model angle (C++ runtime, one stride per
    call) against the recording's true angle `horizon` samples after each window's end."""
    man = json.loads((Path(fp32_bundle) / "manifest.json").read_text())
    raw = recording_for_bundle(rec, man)
    p32, pq = runtime_predict(fp32_bundle, raw), runtime_predict(quant_bundle, raw)
    a32, aq = p32["raw_angle_deg"].astype(float), pq["raw_angle_deg"].astype(float)
    t = (p32["sample_index"] + man["window"]["horizon"]) / float(man["fs_hz"])
    truth = np.interp(t, np.arange(len(rec.angle)) / rec.angle_fs, rec.angle)
    ok = (t <= (len(rec.angle) - 1) / rec.angle_fs) & np.isfinite(a32) & np.isfinite(aq)
    if not ok.any():
        raise ConfigError(f"recording {rec.subject}/{rec.trial} gives no prediction with a true angle to compare")
    r32 = float(np.sqrt(np.mean((a32[ok] - truth[ok]) ** 2)))
    rq = float(np.sqrt(np.mean((aq[ok] - truth[ok]) ** 2)))
    dev = np.abs(aq[ok] - a32[ok])
    return {"test": f"{rec.subject}/{rec.trial}", "predictions": int(ok.sum()), "rmse_fp32_deg": r32,
            "rmse_quantized_deg": rq, "delta_rmse_deg": rq - r32, "angle_dev_vs_fp32_max_deg": float(dev.max()),
            "angle_dev_vs_fp32_mean_deg": float(dev.mean())}


def pooled_accuracy_cost(fp32_bundle, quant_bundle, recs) -> dict:
    """accuracy_cost over several recordings, RMSEs pooled over all their predictions."""
    parts = [accuracy_cost(fp32_bundle, quant_bundle, r) for r in recs]
    n = np.array([p["predictions"] for p in parts], float)

    def pool(key):
        return float(np.sqrt(np.sum(n * np.array([p[key] for p in parts]) ** 2) / n.sum()))

    r32, rq = pool("rmse_fp32_deg"), pool("rmse_quantized_deg")
    return {"test": ", ".join(p["test"] for p in parts), "predictions": int(n.sum()), "rmse_fp32_deg": r32,
            "rmse_quantized_deg": rq, "delta_rmse_deg": rq - r32,
            "angle_dev_vs_fp32_max_deg": max(p["angle_dev_vs_fp32_max_deg"] for p in parts),
            "angle_dev_vs_fp32_mean_deg": float(np.sum(n * [p["angle_dev_vs_fp32_mean_deg"] for p in parts]) / n.sum()),
            "per_recording": parts}
