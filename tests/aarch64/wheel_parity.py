"""The aarch64 wheel's parity with x86-64 (scripts/test-aarch64-wheel.sh runs this; not a pytest file).

    python wheel_parity.py write REF.npz    # on x86-64: the reference predictions
    python wheel_parity.py check REF.npz    # on aarch64 (emulated): the same within tolerance

Both bundles of tests/runtime/data run over the fixture recording with three block splits. The check
uses the tolerances of tests/runtime/test_runtime_fixture.py (rtol = atol = 1e-5, flags and sample
indices exact) against both the x86-64 predictions and the offline pipeline's expected_*.csv.
"""
from __future__ import annotations

import platform
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DATA = HERE.parent / "runtime" / "data"
FIELDS = ("angle_deg", "raw_angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end")
SPLITS = ((0, 3), (1, 60), (2, 900))


def predictions() -> dict[str, np.ndarray]:
    import gaitcast

    raw = np.loadtxt(DATA / "recording.csv", delimiter=",", skiprows=1, dtype=np.float32)
    out = {}
    for name in ("decoupled", "direct"):
        rt = gaitcast.Runtime(DATA / name)
        for seed, max_block in SPLITS:
            rt.reset()
            rng, parts, pos = np.random.default_rng(seed), [], 0
            while pos < len(raw):
                k = int(rng.integers(0, max_block + 1))
                parts.append(rt.process(raw[pos:pos + k]))
                pos += k
            p = np.concatenate(parts)
            out[f"{name}/{seed}/sample_index"] = p["sample_index"]
            out[f"{name}/{seed}/flags"] = p["flags"]
            for f in FIELDS:
                out[f"{name}/{seed}/{f}"] = p[f]
    return out


def compare(got: dict[str, np.ndarray], ref, what: str) -> list[str]:
    errors = []
    for key in sorted(k for k in got if k.split("/")[0] in ("decoupled", "direct")):
        name, seed, field = key.split("/")
        if what == "expected":
            exp = np.genfromtxt(DATA / f"expected_{name}.csv", delimiter=",", names=True)
            want = exp[field].astype(got[key].dtype) if field in ("sample_index", "flags") else exp[field]
        else:
            want = ref[key]
        if field in ("sample_index", "flags"):
            ok = want.shape == got[key].shape and np.array_equal(want, got[key])
        else:
            ok = want.shape == got[key].shape and np.allclose(got[key], want, rtol=1e-5, atol=1e-5, equal_nan=True)
        if not ok:
            diff = (np.nanmax(np.abs(got[key] - want)) if want.shape == got[key].shape else "shape "
                    f"{got[key].shape} vs {want.shape}")
            errors.append(f"{key}: differs from the {what} predictions (max |diff| {diff})")
    return errors


def main(argv: list[str]) -> int:
    if len(argv) != 3 or argv[1] not in ("write", "check"):
        print(__doc__, file=sys.stderr)
        return 2
    import gaitcast._core as core

    got = predictions()
    print(f"gaitcast on {platform.machine()}: {core.__file__}, {len(got) // (len(FIELDS) + 2)} runs")
    if argv[1] == "write":
        np.savez(argv[2], **got)
        return 0
    ref = np.load(argv[2])
    errors = compare(got, ref, "x86-64") + compare(got, ref, "expected")
    n = len(got)
    for e in errors:
        print("FAIL", e)
    print(f"aarch64 wheel parity: {n * 2 - len(errors)} passed, {len(errors)} failed "
          f"(against x86-64 and the offline pipeline, rtol=atol=1e-5)")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
