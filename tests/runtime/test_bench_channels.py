"""`gaitcast bench runtime` at any channel count (it once assumed 8), naming the machine class and the
ISA paths that ran."""
import json

import pytest

from gaitcast.cli import main

torch = pytest.importorskip("torch")


@pytest.mark.parametrize("channels", [1, 4, 16, 32])
def test_bench_runtime_works_at_every_channel_count(channels, tmp_path, capsys):
    j = tmp_path / "bench.json"
    # 240 Hz: 1 s windows of 240 samples keep the 32-channel heads small enough for a test
    assert main(["bench", "runtime", "--hops", "20", "--ref-hops", "3", "--channels", str(channels), "--fs", "240",
                 "--json", str(j)]) == 0
    out = capsys.readouterr().out
    fig = json.loads(j.read_text())
    assert fig["channels"] == channels and fig["hops"] == 20 and fig["hop_p50_ms"] > 0
    assert f"{channels} x 240 window" in out
    m = fig["machine"]
    assert m["model"] and m["arch"] and set(m["mlas_kernels"]) == {"sgemm", "qgemm_u8s8", "qnbit_gemm"}
    assert "machine: " in out and "MLAS kernels for these flags" in out and "gaitcast runtime's own code" in out
    assert "compiled code" in m["gaitcast_runtime_isa"]
    # ONNX Runtime's profiler names what ran: the float32 heads as (Fused)Gemm
    assert any(o in ("Gemm", "FusedGemm", "MatMul") for o in fig["operators_ran"]["none"]["model"])


def test_bench_runtime_rejects_zero_channels(capsys):
    assert main(["bench", "runtime", "--channels", "0"]) == 2
    assert "--channels must be >= 1" in capsys.readouterr().err


def test_mlas_paths_follow_the_cpu_flags():
    from gaitcast.bundle.machine import mlas_paths

    x86 = {"arch": "x86_64"}
    assert mlas_paths({**x86, "flags": ["avx", "fma", "avx2"]})["qgemm_u8s8"].startswith("AVX2")
    assert mlas_paths({**x86, "flags": ["avx", "fma", "avx2", "avx_vnni"]})["qnbit_gemm"] == "AVX-VNNI"
    assert mlas_paths({**x86, "flags": ["avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni"]}
                      )["qgemm_u8s8"] == "AVX-512 VNNI"
    assert mlas_paths({"arch": "aarch64", "flags": ["asimd", "asimddp"]})["qgemm_u8s8"].startswith("NEON dot")
    assert mlas_paths({**x86, "flags": ["sse4_1"]})["sgemm"] == "SSE"
