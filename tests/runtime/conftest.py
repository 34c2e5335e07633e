"""Fixtures of the runtime tests: the checked-in bundles (make_runtime_bundles.py) and a small
bundle exported from the training side's networks (random weights) with a synthetic recording."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import gaitcast  # noqa: F401  (telemetry off before onnxruntime loads)

from runtimehelpers import DATA, SMALL, SMALL_CHANNELS  # noqa: E402


@pytest.fixture
def bundle_copy(tmp_path):
    """A writable copy of a checked-in bundle."""
    def make(name="decoupled"):
        dst = tmp_path / name
        shutil.copytree(DATA / name, dst)
        return dst
    return make


@pytest.fixture(scope="session")
def synth_recording():
    """One synthetic walking recording (4 channels at 400 Hz, 20 s): 'real' windows."""
    from gaitcast.data.synth import generate

    ds = generate(subjects=1, speeds=(3.0,), trials=1, duration_s=20.0, emg_fs=SMALL["fs"], seed=3,
                  channels=SMALL_CHANNELS)
    return ds.recordings[0]


def _export(out, rec, variant: str, seed: int):
    torch = pytest.importorskip("torch")
    from gaitcast import dsp
    from gaitcast.data.masks import subject_mask
    from gaitcast.training.export import export_models, real_windows
    from gaitcast.training.models import Variant, build_model
    from gaitcast.training.models.proposed import GaitModelExport
    from gaitcast.training.models.timing import TimingExport, TimingPredictor

    torch.manual_seed(seed)
    C, L, fs = SMALL["C"], SMALL["L"], SMALL["fs"]
    v = Variant.parse(variant)
    net = build_model("proposed", C, L, variant).eval()
    # Non-trivial normalisation and batch-norm statistics, as a trained run would have.
    with torch.no_grad():
        net.target_mean.copy_(torch.tensor([0.5, 30.0, 20.0] if v.A else [35.0]))
        net.target_std.copy_(torch.tensor([3.0, 40.0, 30.0] if v.A else [60.0]))
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    model = GaitModelExport(net).eval()
    timing = TimingExport(TimingPredictor(C, L).eval()).eval() if v.C else None
    design = dsp.design_chain(fs, band=(20.0, 170.0), order=4, notch_hz=50.0)
    mean, std = dsp.calibrate(rec.emg, design)
    mask = subject_mask([rec], bins=100, design=design) if v.C else None
    real = real_windows(rec.emg, fs, design, mean, std, L, n=6)
    parity = export_models(out, model=model, timing=timing, channels=list(SMALL_CHANNELS), fs=fs, window_length=L,
                           stride=SMALL["S"], horizon=SMALL["H"], design=design, mean=mean, std=std,
                           decoupled=v.A, activation_filter=v.C, mask=mask, real_windows=real,
                           safety={"min_angle_deg": -90.0, "max_angle_deg": 200.0, "max_rate_deg_s": 1e5},
                           provenance={"run": "tests/runtime (random weights)"})
    return out, model, timing, parity


@pytest.fixture(scope="session")
def exported(tmp_path_factory, synth_recording):
    """{variant: (bundle, torch model, torch timing, parity)} for the proposed model (A,B,C) and the
    one-head variant without timing/filter (none)."""
    root = tmp_path_factory.mktemp("exported")
    return {"A,B,C": _export(root / "abc", synth_recording, "A,B,C", 0),
            "none": _export(root / "none", synth_recording, "none", 1)}
