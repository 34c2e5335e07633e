"""Which ONNX form of the fully connected heads ONNX Runtime runs fastest on this CPU:

    python experiments/head_forms.py [--channels 8] [--rounds 7] [--runs 200]

The hop's cost is three (C*47*16) -> 500 layers (the timing predictor's head and the pattern and
amplitude heads; 6016 inputs at 8 channels). This builds a graph of just those three layers,
reading one input row, in each candidate form, and times `InferenceSession.run` (one thread, the
runtime's session options) in interleaved rounds, so every form sees the same machine load. It
prints the CPU, ONNX Runtime's version, and per form the weight bytes, the median time, the rate
at which the weights were read and that rate against a plain numpy read of a buffer of the same
size measured in the same run (docs/bundle.md, "Why w8 was slow on AVX2").
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")


def build(form: str, K: int, N: int, heads: int = 3, seed: int = 0) -> bytes:
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from gaitcast.bundle.quantize import _blockwise_q4, _blockwise_q8, per_channel_s8

    rng = np.random.default_rng(seed)
    nodes, inits, outs = [], [], []
    for h in range(heads):
        w = (rng.standard_normal((K, N)) / np.sqrt(K)).astype(np.float32)  # (K, N): x @ w
        b = (rng.standard_normal(N) * 0.1).astype(np.float32)
        o = f"y{h}"
        outs.append(helper.make_tensor_value_info(o, TensorProto.FLOAT, [1, N]))
        if form == "float32":  # as torch exports a Linear: (N, K) weight, transB
            inits += [numpy_helper.from_array(np.ascontiguousarray(w.T), f"w{h}"), numpy_helper.from_array(b, f"b{h}")]
            nodes.append(helper.make_node("Gemm", ["x", f"w{h}", f"b{h}"], [o], transB=1))
        elif form.startswith("nbits"):  # nbits<bits>_b<block>_a<level>
            bits, block, level = (int(p[1:]) if i else int(p[5:]) for i, p in enumerate(form.split("_")))
            q, s = (_blockwise_q8 if bits == 8 else _blockwise_q4)(w.T.astype(np.float64), block)
            inits += [numpy_helper.from_array(q, f"q{h}"), numpy_helper.from_array(s, f"s{h}"),
                      numpy_helper.from_array(b, f"b{h}")]
            nodes.append(helper.make_node("MatMulNBits", ["x", f"q{h}", f"s{h}", "", "", f"b{h}"], [o],
                                          domain="com.microsoft", K=K, N=N, bits=bits, block_size=block,
                                          accuracy_level=level))
        elif form.startswith("dqmm"):  # DynamicQuantizeMatMul: per-channel s8 weights (dqmm7: |q| <= 63)
            q, s = per_channel_s8(w, 63 if form == "dqmm7" else 127)
            inits += [numpy_helper.from_array(q, f"q{h}"), numpy_helper.from_array(s, f"s{h}"),
                      numpy_helper.from_array(np.zeros(N, np.int8), f"z{h}"), numpy_helper.from_array(b, f"b{h}")]
            nodes.append(helper.make_node("DynamicQuantizeMatMul", ["x", f"q{h}", f"s{h}", f"z{h}", f"b{h}"], [o],
                                          domain="com.microsoft"))
        else:
            raise SystemExit(f"unknown form {form}")
    g = helper.make_graph(nodes, "heads", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, K])], outs,
                          inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17), helper.make_opsetid("com.microsoft", 1)])
    m.ir_version = 8
    return m.SerializeToString()


def session(data: bytes, prepack: bool = True):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.add_session_config_entry("session.disable_prepacking", "0" if prepack else "1")
    return ort.InferenceSession(data, so, providers=["CPUExecutionProvider"])


def main() -> None:
    import onnxruntime as ort

    from gaitcast.bundle.machine import describe_machine
    from gaitcast.apps.bench.runtime import stream_read_gbps
    from gaitcast.bundle.quantize import weight_bytes_of

    ap = argparse.ArgumentParser()
    ap.add_argument("--channels", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--forms", default="float32,nbits8_b32_a4,nbits8_b64_a4,nbits8_b128_a4,nbits8_b256_a4,"
                                       "nbits8_b128_a0,nbits4_b32_a4,nbits4_b128_a4,dqmm,dqmm7")
    a = ap.parse_args()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass
    K, N = a.channels * 47 * 16, 500
    print(describe_machine())
    print(f"ONNX Runtime {ort.__version__}; three {K} -> {N} layers, batch 1, one thread; "
          f"load average {os.getloadavg()[0]:.2f} at the start")
    forms = a.forms.split(",")
    sess, nbytes = {}, {}
    x = np.random.default_rng(1).standard_normal((1, K)).astype(np.float32)
    ref = None
    for f in forms:
        data = build(f, K, N)
        sess[f] = session(data)  # prepacking on: off makes the float32 Gemm transpose its weight each run here
        nbytes[f] = weight_bytes_of(data)
        y = sess[f].run(None, {"x": x})
        ref = y if f == "float32" else ref
        if ref is not None and f != "float32":
            err = max(float(np.abs(p - r).max() / np.abs(r).max()) for p, r in zip(y, ref))
            print(f"  {f}: max |out - float32| / max |float32| = {err:.2e}")
    times = {f: [] for f in forms}
    bw = []
    for _ in range(a.rounds):
        bw.append(stream_read_gbps(nbytes["float32"] // 4, seconds=0.2))
        for f in forms:
            s = sess[f]
            for _ in range(10):
                s.run(None, {"x": x})
            ts = []
            for _ in range(a.runs):
                t0 = time.perf_counter_ns()
                s.run(None, {"x": x})
                ts.append(time.perf_counter_ns() - t0)
            times[f].append(float(np.median(ts)) / 1e3)
    ref_gbps = float(np.median(bw))
    print(f"bandwidth reference (numpy read of {nbytes['float32'] / 4e6:.1f} MB): {ref_gbps:.1f} GB/s; "
          f"load average {os.getloadavg()[0]:.2f} at the end")
    print(f"{'form':<18}{'weights MB':>11}{'median us':>11}{'spread us':>16}{'GB/s':>7}{'of ref':>8}")
    for f in forms:
        m = float(np.median(times[f]))
        gbps = nbytes[f] / (m * 1e3)
        print(f"{f:<18}{nbytes[f] / 1e6:>11.2f}{m:>11.1f}{min(times[f]):>8.1f}-{max(times[f]):<7.1f}"
              f"{gbps:>7.1f}{100 * gbps / ref_gbps:>7.0f}%")


if __name__ == "__main__":
    main()
