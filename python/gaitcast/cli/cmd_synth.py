"""`gaitcast synth --out DIR ...`: write a synthetic native dataset (gaitcast.data.synth)."""
from __future__ import annotations
from gaitcast.data import save_dataset
from gaitcast.data.synth import generate
import argparse
import time


def _floats(s: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in s.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {s!r}") from None


def _names(s: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in s.split(",") if x.strip())


def register(sub) -> None:
    p = sub.add_parser("synth", help="generate a synthetic gait dataset (native format)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--subjects", type=int, default=10)
    p.add_argument("--speeds", type=_floats, default=(2.5, 3.0, 3.5, 4.0), metavar="KMH,...")
    p.add_argument("--trials", type=int, default=4, help="trials per subject and speed")
    p.add_argument("--duration", type=float, default=60.0, metavar="SECONDS", help="trial length")
    p.add_argument("--channels", type=_names, default=("RF", "VL", "VM", "TA", "BF", "ST", "GM", "GL"),
                   metavar="RF,VL,...")
    p.add_argument("--emg-fs", type=float, default=1200.0, metavar="HZ")
    p.add_argument("--angle-fs", type=float, default=60.0, metavar="HZ")
    p.add_argument("--mains", type=float, default=50.0, metavar="HZ", help="mains frequency (0: none)")
    p.add_argument("--pauses", type=int, default=0, help="standing pauses (2-5 s) per trial")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run)


def _run(args) -> int:
    t0 = time.perf_counter()
    ds = generate(subjects=args.subjects, speeds=args.speeds, trials=args.trials, duration_s=args.duration,
                  channels=args.channels, emg_fs=args.emg_fs, angle_fs=args.angle_fs, seed=args.seed,
                  mains_hz=args.mains, pauses=args.pauses)
    save_dataset(ds, args.out)
    dt = time.perf_counter() - t0
    total = sum(r.duration_s for r in ds)
    print(f"wrote {len(ds)} recordings ({len(ds.subjects())} subjects, {total:.0f} s of gait) to {args.out} "
          f"in {dt:.1f} s ({total / dt:.0f}x real time)")
    return 0
