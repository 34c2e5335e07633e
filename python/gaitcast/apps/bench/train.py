"""`gaitcast bench train`: training speed of the proposed model (encoder + both heads + activation
decoder) at batch 512 on 8 x 1200 windows, against the straightforward nn.Conv2d layers measured in
the same run, and the efficiency = model FLOP/s (from the layer shapes) / float32 matmul FLOP/s.

Also: the same training step fed by the real data pipeline (synthetic recordings -> C++ chain ->
window views -> activation filter + mask targets) vs random tensors of the same shape; the pipeline
must not be the bottleneck (ratio >= 0.9).
"""
from __future__ import annotations

import time

from gaitcast.apps.bench._common import add_json_arg, pin_one_core, write_json
from gaitcast.data.synth import DEFAULT_CHANNELS, generate
from gaitcast.errors import ConfigError
import numpy as np
import warnings


def register(sub) -> None:
    p = sub.add_parser("train", help="training samples/s, efficiency, speed-up vs plain nn.Conv2d layers")
    p.add_argument("--batch", type=int, default=512)
    p.add_argument("--channels", type=int, default=8)
    p.add_argument("--length", type=int, default=1200)
    p.add_argument("--steps", type=int, default=4, help="timed training steps per variant (median)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads (default 1, pinned to one core: the goals are per core; 0 = all cores)")
    p.add_argument("--no-pipeline", action="store_true", help="skip the real-window pipeline measurement")
    add_json_arg(p)
    p.set_defaults(func=run)


def _median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def matmul_flops(n: int = 1024, reps: int = 10) -> float:
    import torch  # deferred: torch (train extra)

    a, b = torch.randn(n, n), torch.randn(n, n)
    c = torch.empty(n, n)
    for _ in range(2):
        torch.mm(a, b, out=c)
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        torch.mm(a, b, out=c)
        best = min(best, time.perf_counter() - t0)
    return 2 * n ** 3 / best


def run(args) -> int:
    from gaitcast.training.flops import proposed_flops  # deferred: torch (train extra)
    from gaitcast.training.models.plain import PlainGaitModel, copy_into_fast  # deferred: torch (train extra)
    from gaitcast.training.models.proposed import GaitModel  # deferred: torch (train extra)
    import torch  # deferred: torch (train extra)
    import torch.nn.functional as F  # deferred: torch (train extra)


    if args.batch < 2 or args.steps < 1:
        raise ConfigError("--batch must be >= 2 and --steps >= 1")
    if args.threads == 1:
        pin_one_core()
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    B, C, L = args.batch, args.channels, args.length
    torch.manual_seed(0)
    plain, fast = PlainGaitModel(C, L), GaitModel(C, L)
    copy_into_fast(plain, fast)
    with torch.no_grad():
        x = torch.randn(16, C, L)
        a, b = plain(x), fast(x)
        diff = max(float((a[k] - b[k]).abs().max()) for k in a)
    x = torch.randn(B, C, L)
    tg, ta, tm = torch.randn(B, 1), torch.randn(B, 2), torch.rand(B, C, L)

    def stepper(model):
        opt = torch.optim.Adam(model.parameters(), lr=1e-4, betas=(0.9, 0.99))

        def step(xb=x, g=tg, am=ta, mk=tm):
            opt.zero_grad(set_to_none=True)
            o = model(xb)
            loss = F.mse_loss(o["pattern"], g) + F.mse_loss(o["amplitude"], am) + F.mse_loss(o["mask"], mk)
            loss.backward()
            opt.step()
        return step

    sp, sf = stepper(plain), stepper(fast)
    sp(), sf()  # warm-up (allocator, kernels)
    tp, tf, mms = [], [], []
    for _ in range(args.steps):  # interleaved: load from other processes hits all three alike
        t0 = time.perf_counter(); sp(); tp.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); sf(); tf.append(time.perf_counter() - t0)
        mms.append(matmul_flops(reps=5))
    fast_sps, plain_sps = B / _median(tf), B / _median(tp)
    mm = _median(mms)
    fl = proposed_flops(C, L)
    figures = {
        "batch": B, "channels": C, "length": L, "threads": torch.get_num_threads(), "steps": args.steps,
        "samples_per_s": round(fast_sps, 1), "plain_samples_per_s": round(plain_sps, 1),
        "speedup_vs_plain": round(fast_sps / plain_sps, 3),
        "model_gflop_per_sample": round(fl["train"] / 1e9, 5),
        "model_gflops": round(fl["train"] * fast_sps / 1e9, 2), "matmul_gflops": round(mm / 1e9, 2),
        "efficiency": round(fl["train"] * fast_sps / mm, 3),
        "max_abs_output_diff_vs_plain": diff,
    }
    print(f"proposed model, batch {B}, {C} x {L}, {figures['threads']} thread(s)")
    print(f"  fast layers   {fast_sps:8.1f} samples/s")
    print(f"  plain Conv2d  {plain_sps:8.1f} samples/s   speed-up {figures['speedup_vs_plain']:.2f}x")
    print(f"  model {figures['model_gflops']:.1f} GFLOP/s of matmul {figures['matmul_gflops']:.1f} GFLOP/s: "
          f"efficiency {figures['efficiency']:.3f}")
    print(f"  outputs vs plain: max |diff| {diff:.2e}")
    if not args.no_pipeline:
        figures.update(_pipeline(fast, stepper, B, C, L, args.steps, tf))
        print(f"  real windows  {figures['pipeline_samples_per_s']:8.1f} samples/s = "
              f"{figures['pipeline_ratio']:.3f} x random tensors ({figures['random_samples_per_s']:.1f})")
    write_json(args.json, figures)
    return 0


def _pipeline(model, stepper, B, C, L, steps, _):
    """Training steps fed by the real pipeline vs by random tensors, interleaved."""
    from gaitcast.training import pipeline as pl  # deferred: torch (train extra)
    from gaitcast.training.config import load_config  # deferred: torch (train extra)
    from gaitcast.training.steps import Batcher, epoch_batches  # deferred: torch (train extra)
    import torch  # deferred: torch (train extra)


    chans = tuple(DEFAULT_CHANNELS)[:C] if C <= len(DEFAULT_CHANNELS) else None
    if chans is None or L != 1200:
        return {"pipeline_note": "pipeline measured only for <= 8 channels x 1200 samples (1 s at 1200 Hz)"}
    cfg = load_config()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = generate(subjects=2, speeds=(3.0,), trials=1, duration_s=30 + B * 0.05 * (steps + 2) / 2,
                      channels=chans, seed=1)
    ws, masks_t = pl.dataset_windowset(ds, cfg)
    batcher = Batcher(ws, masks_t, True, None, use_filter=True, predict_mask=True, perturb=0.05)
    rng = np.random.default_rng(0)
    idx_all = epoch_batches(len(ws), B, rng)
    step = stepper(model)
    xr, gr, ar, mr = torch.randn(B, C, L), torch.randn(B, 1), torch.randn(B, 2), torch.rand(B, C, L)
    t_real, t_rand = [], []
    for i in range(steps + 1):
        idx = idx_all[i % len(idx_all)]
        if idx.size != B:
            idx = idx_all[0]
        t0 = time.perf_counter()
        b = batcher(idx, rng)
        step(b["x"], b["y"][:, :1], b["y"][:, 1:3], b["mask"])
        t1 = time.perf_counter()
        step(xr, gr, ar, mr)
        t2 = time.perf_counter()
        if i:  # first round is warm-up
            t_real.append(t1 - t0)
            t_rand.append(t2 - t1)
    real, rand = B / _median(t_real), B / _median(t_rand)
    return {"pipeline_samples_per_s": round(real, 1), "random_samples_per_s": round(rand, 1),
            "pipeline_ratio": round(real / rand, 3)}
