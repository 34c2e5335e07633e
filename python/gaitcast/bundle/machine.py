"""Which machine class a benchmark figure belongs to: the CPU model, the instruction-set features
that decide which kernels run (ONNX Runtime's MLAS picks its GEMM and quantised-GEMM kernels from
cpuid at start-up, in the order below), and the ONNX Runtime operators that ran.

MLAS does not report the kernel it picked, so `mlas_paths` applies its dispatch order
(onnxruntime/core/mlas/lib/platform.cpp: AVX-512 core/VNNI > AVX-VNNI > AVX2+FMA > SSE on x86-64,
dot-product / i8mm NEON on aarch64) to the flags the kernel reports; the operators that ran come
from ONNX Runtime's own profiler (`ops_that_ran`).
"""
from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

# Flags that change which kernels MLAS runs (x86-64: /proc/cpuinfo names; aarch64: Features names).
X86_FLAGS = ("sse4_1", "avx", "fma", "avx2", "f16c", "avx_vnni", "avx512f", "avx512bw", "avx512vl",
             "avx512_vnni", "avx512_bf16", "amx_tile", "amx_int8")
ARM_FLAGS = ("asimd", "asimddp", "i8mm", "sve", "sve2", "bf16", "fphp")


def cpu_info() -> dict:
    """{'model', 'arch', 'cores', 'flags'} from /proc/cpuinfo (Linux); the flags listed above only."""
    arch = platform.machine()
    model, flags = platform.processor() or arch, set()
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, val = line.partition(":")
        key = key.strip().lower()
        if key in ("model name", "hardware", "cpu model") and model in (arch, "", platform.processor()):
            model = val.strip()
        elif key in ("flags", "features") and not flags:
            flags = set(val.split())
    wanted = ARM_FLAGS if arch in ("aarch64", "arm64") else X86_FLAGS
    return {"model": model, "arch": arch, "cores": os.cpu_count(), "flags": [f for f in wanted if f in flags]}


def mlas_paths(info: dict | None = None) -> dict:
    """The kernel families MLAS dispatches to on this CPU, by its own cpuid rules:
    float GEMM, int8 GEMM (MatMulInteger / DynamicQuantizeMatMul) and the n-bit GEMM
    (MatMulNBits, accuracy level 4)."""
    info = info or cpu_info()
    f = set(info["flags"])
    if info["arch"] in ("aarch64", "arm64"):
        i8 = "NEON i8mm (smmla)" if "i8mm" in f else "NEON dot product (sdot)" if "asimddp" in f else "NEON"
        return {"sgemm": "NEON", "qgemm_u8s8": i8, "qnbit_gemm": i8}
    if {"avx512f", "avx512bw", "avx512vl"} <= f:
        vnni = "avx512_vnni" in f
        return {"sgemm": "AVX-512F", "qgemm_u8s8": "AVX-512 VNNI" if vnni else "AVX-512BW",
                "qnbit_gemm": "AVX-512 VNNI" if vnni else "AVX-512"}
    if {"avx2", "fma"} <= f:
        vnni = "avx_vnni" in f
        return {"sgemm": "FMA3 (AVX2)", "qgemm_u8s8": "AVX-VNNI" if vnni else "AVX2 (vpmaddubsw, no VNNI)",
                "qnbit_gemm": "AVX-VNNI" if vnni else "AVX2 (no VNNI)"}
    return {"sgemm": "SSE", "qgemm_u8s8": "SSE4.1" if "sse4_1" in f else "SSE2", "qnbit_gemm": "SSE / generic"}


def runtime_isa() -> str:
    """The instruction set gaitcast's own C++ runtime code (filter, window, masking, safety) was
    compiled for (from the compiler's predefined macros in gaitcast._core)."""
    try:
        from gaitcast import _core  # deferred: the compiled extension (absent in a source-only checkout)

        return _core.runtime.isa()
    except (ImportError, AttributeError):
        return "unknown (gaitcast._core without isa())"


def ops_that_ran(onnx_path, prepack: bool = True, runs: int = 3) -> dict:
    """{op type: total microseconds over `runs` runs} from ONNX Runtime's profiler for the model,
    after its graph optimisations (so fused ops such as FusedGemm or DynamicQuantizeMatMul show
    as what actually ran), one thread."""
    import onnxruntime as ort  # deferred: onnxruntime, loaded after gaitcast has turned its telemetry off

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.add_session_config_entry("session.disable_prepacking", "0" if prepack else "1")
    with tempfile.TemporaryDirectory() as d:
        so.enable_profiling = True
        so.profile_file_prefix = str(Path(d) / "p")
        s = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
        i = s.get_inputs()[0]
        x = np.zeros([int(v) for v in i.shape], np.float32)
        for _ in range(runs):
            s.run(None, {i.name: x})
        events = json.loads(Path(s.end_profiling()).read_text())
    ops: dict = {}
    for e in events:
        a = e.get("args", {})
        if e.get("cat") == "Node" and e.get("name", "").endswith("_kernel_time") and "op_name" in a:
            ops[a["op_name"]] = ops.get(a["op_name"], 0.0) + float(e.get("dur", 0))
    return ops


def describe_machine(info: dict | None = None) -> str:
    """One line per fact, for the head of a benchmark's output."""
    info = info or cpu_info()
    paths = mlas_paths(info)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"machine: {info['model']} ({info['arch']}, {info['cores']} cores), ISA flags: "
            f"{' '.join(info['flags']) or 'none of interest'}; load average {load:.2f}\n"
            f"ONNX Runtime MLAS kernels for these flags: float GEMM {paths['sgemm']}, int8 GEMM "
            f"{paths['qgemm_u8s8']}, n-bit GEMM {paths['qnbit_gemm']}\n"
            f"gaitcast runtime's own code: {runtime_isa()}")
