"""The synthetic gait generator: gaitcast's embedded default data (demo, tests, first run).

Every effect and its source is listed in docs/synthetic-data.md. In short: one latent gait phase
psi(t) (stride k spans psi in [k, k+1)) with stride-to-stride variation drives both streams. The EMG
at time t is the measured envelope of each muscle at psi(t) times a per-stride drive, carried by
noise with the measured raw-EMG spectrum; the knee angle at time t is the measured knee curve at
psi(t - EMD), scaled by the same per-stride drive. So EMG leads the joint by the electromechanical
delay, and a stride's timing and amplitude are visible in its EMG before they reach the knee.

Deterministic: every random draw comes from numpy Generators seeded with (seed, role, indices), so a
subject is the same whatever other subjects or speeds are generated with it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from gaitcast.data.recording import DEFAULT_CHANNELS, Dataset, Recording, check_channels
from gaitcast.errors import ConfigError
from gaitcast.data.reference import load_reference

GENERATOR_VERSION = 1
DEFAULT_SPEEDS = (2.5, 3.0, 3.5, 4.0)
# Neighbouring muscles whose electrodes pick up each other's signal (cross-talk pairs).
NEIGHBOURS = (("RF", "VL"), ("RF", "VM"), ("VL", "VM"), ("BF", "ST"), ("ST", "SM"), ("BF", "SM"),
              ("GM", "GL"), ("GM", "SO"), ("GL", "SO"), ("TA", "PL"), ("GL", "PL"))
# Stride time at the reference speed and leg length (see docs/synthetic-data.md, "Cadence").
T_REF_S, V_REF_MS, LEG_REF_M = 1.09, 4.0 / 3.6, 0.93
ENVELOPE_CONTRAST = 1.5
TABLE_POINTS = 1000  # the 100-point reference curves, upsampled (periodic Fourier) for lookup


@dataclass(frozen=True)
class SubjectParams:
    """Inter-subject variation, drawn once per subject."""

    name: str
    height_cm: float
    weight_kg: float
    leg_m: float
    stride_factor: float
    knee_amp: float
    knee_offset_deg: float
    emd_s: float
    gain: tuple           # per channel, multiplies the reference RMS amplitude
    timing_shift: tuple   # per channel, cycles
    crosstalk: tuple      # per NEIGHBOURS pair present in the channel set
    noise_uv: float
    mains_uv: float
    artefact_uv: float
    burst_rate_hz: float


def _tables():
    from scipy.signal import resample  # deferred: scipy (filter design only; a board runs stored coefficients)


    ref = load_reference()
    knee = np.asarray(ref["knee_flexion_deg"]["mean"], float)
    env = {k: np.asarray(v, float) for k, v in ref["emg_envelope"]["curves"].items()}
    up = lambda y: resample(y, TABLE_POINTS)  # noqa: E731 - periodic: the cycle closes on itself
    knee_t = up(knee)
    env_t = {}
    for k, v in env.items():
        e = np.clip(up(v), 0, None)
        e = (e - e.min()) / (e.max() - e.min())
        # Averaged envelopes are smeared by stride-to-stride timing variation and the envelope
        # low-pass; a single stride's activation is sharper (docs/synthetic-data.md, "Envelopes").
        env_t[k] = e ** ENVELOPE_CONTRAST
    return ref, knee_t, env_t


def _lookup(table: np.ndarray, phase: np.ndarray) -> np.ndarray:
    n = table.size
    return np.interp(phase * n, np.arange(n + 1), np.append(table, table[0]))


def _ar1(rng, n: int, sd: float, rho: float = 0.5) -> np.ndarray:
    """Stationary AR(1) sequence: consecutive strides resemble each other (long-range gait variability
    is approximated by one correlation step)."""
    e = rng.standard_normal(n) * sd * math.sqrt(1 - rho * rho)
    out = np.empty(n)
    out[0] = rng.standard_normal() * sd
    for i in range(1, n):
        out[i] = rho * out[i - 1] + e[i]
    return out


def draw_subject(seed: int, index: int, channels) -> SubjectParams:
    rng = np.random.default_rng([seed, 1, index])
    height = rng.uniform(156, 186)
    bmi = rng.uniform(19, 28)
    pairs = [p for p in NEIGHBOURS if p[0] in channels and p[1] in channels]
    return SubjectParams(
        name=f"S{index + 1:02d}", height_cm=round(height, 2), weight_kg=round(bmi * (height / 100) ** 2, 2),
        leg_m=0.53 * height / 100, stride_factor=float(np.exp(rng.normal(0, 0.04))),
        knee_amp=rng.uniform(0.85, 1.15), knee_offset_deg=rng.uniform(-3, 5), emd_s=rng.uniform(0.04, 0.10),
        gain=tuple(np.clip(np.exp(rng.normal(0, 0.25, len(channels))), 0.6, 1.6)),
        timing_shift=tuple(rng.normal(0, 0.015, len(channels))),
        crosstalk=tuple(rng.uniform(0.02, 0.10, len(pairs))),
        noise_uv=rng.uniform(0.5, 2), mains_uv=rng.uniform(1, 10), artefact_uv=rng.uniform(5, 30),
        burst_rate_hz=rng.uniform(0.05, 0.3))


def stride_time(params: SubjectParams, speed_kmh: float) -> float:
    """Mean stride time: Froude-similar scaling with leg length, stride frequency ~ sqrt(speed)."""
    v = speed_kmh / 3.6
    return T_REF_S * math.sqrt(params.leg_m / LEG_REF_M) * (v / V_REF_MS) ** -0.5 * params.stride_factor


def _carrier_fir(ref: dict, fs: float, taps: int = 129) -> np.ndarray:
    """FIR whose magnitude response follows the measured raw-EMG spectrum (unit output variance)."""
    from scipy.signal import firwin2  # deferred: scipy (filter design only; a board runs stored coefficients)

    f = np.asarray(ref["raw_emg"]["freq_hz"])
    g = np.sqrt(np.asarray(ref["raw_emg"]["psd_norm"]))
    g20 = np.interp(20.0, f, g)
    g = np.where(f < 20, g20 * (f / 20.0) ** 2, g)  # below 20 Hz is artefact, modelled separately
    nyq = fs / 2
    if nyq > f[-1]:  # extend a measured 500 Hz band with a steep decay up to Nyquist
        f = np.append(f, nyq)
        g = np.append(g, g[-1] * 0.1)
    keep = f < nyq
    f = np.append(f[keep], nyq)
    g = np.append(g[keep], np.interp(nyq, np.asarray(ref["raw_emg"]["freq_hz"]), np.sqrt(ref["raw_emg"]["psd_norm"])) * 0.1
                  if nyq <= ref["raw_emg"]["freq_hz"][-1] else g[-1])
    h = firwin2(taps, f / nyq, g / g.max())
    return h / np.sqrt(np.sum(h * h))


def generate_recording(params: SubjectParams, speed_kmh: float, trial: int, duration_s: float,
                       channels=DEFAULT_CHANNELS, emg_fs: float = 1200.0, angle_fs: float = 60.0,
                       seed: int = 0, mains_hz: float = 50.0, subject_index: int = 0,
                       speed_index: int = 0, emd_s: float | None = None, pauses: int = 0) -> Recording:
    from scipy import signal  # deferred: scipy (filter design only; a board runs stored coefficients)

    ref, knee_t, env_t = _tables()
    chans = tuple(channels)
    missing = [c for c in chans if c not in env_t]
    if missing:
        raise ConfigError(f"no reference envelope for muscle(s) {missing}; the generator models "
                          f"{', '.join(env_t)}")
    rng = np.random.default_rng([seed, 2, subject_index, speed_index, trial])
    emd = params.emd_s if emd_s is None else float(emd_s)
    v = speed_kmh / 3.6
    T = stride_time(params, speed_kmh)
    n_str = int((duration_s + 2.0) / T * 1.3) + 4
    Tk = T * np.exp(_ar1(rng, n_str, 0.025))            # stride-time CV ~2.5 %
    ak = 1.0 + _ar1(rng, n_str, 0.05)                   # per-stride drive (amplitude)
    ok = _ar1(rng, n_str, 0.8)                          # per-stride knee offset, degrees
    t0 = -(1.0 + rng.uniform(0, 1) * T)
    tk = t0 + np.concatenate([[0.0], np.cumsum(Tk)])
    kk = np.arange(tk.size, dtype=float)
    mid = kk[:-1] + 0.5
    # Standing pauses: psi stops at mid-stance (knee near extension) for 2-5 s, muscles go quiet.
    knots_t, knots_psi, quiet = tk.copy(), kk.copy(), []
    if pauses:
        cand = np.flatnonzero((tk[:-1] > 3.0) & (tk[:-1] < duration_s - 8.0))
        for k in np.sort(rng.choice(cand, size=min(pauses, cand.size), replace=False)) if cand.size else []:
            length = rng.uniform(2.0, 5.0)
            i = int(np.searchsorted(knots_psi, k + 0.45))
            tp = float(np.interp(k + 0.45, knots_psi, knots_t))
            knots_t = np.concatenate([knots_t[:i], [tp, tp + length], knots_t[i:] + length])
            knots_psi = np.concatenate([knots_psi[:i], [k + 0.45, k + 0.45], knots_psi[i:]])
            quiet = [(a + length * (a > tp), b + length * (b > tp)) for a, b in quiet] + [(tp, tp + length)]
    heel_strikes = np.interp(kk, knots_psi, knots_t)  # heel strike = 0 % of the reference cycle

    # --- knee angle (60 Hz, as from motion capture): the joint follows psi delayed by the EMD
    speed_amp = 1.0 + 0.08 * (v - V_REF_MS) / 0.42
    ta = np.arange(int(round(duration_s * angle_fs))) / angle_fs
    psi_a = np.interp(ta - emd, knots_t, knots_psi)
    mid_knee = 0.5 * (knee_t.max() + knee_t.min())
    shape = _lookup(knee_t, psi_a % 1.0) - mid_knee
    angle = (mid_knee + params.knee_offset_deg + np.interp(psi_a, mid, ok)
             + shape * params.knee_amp * speed_amp * np.interp(psi_a, mid, ak))
    angle = angle + rng.normal(0, 0.3, angle.size)      # marker noise

    # --- raw EMG (1200 Hz): envelope(psi(t)) x drive x spectrally shaped carrier
    n = int(round(duration_s * emg_fs))
    te = np.arange(n) / emg_fs
    psi_e = np.interp(te, knots_t, knots_psi)
    drive = (1.0 + 1.5 * (np.interp(psi_e, mid, ak) - 1.0)) * (v / V_REF_MS) ** 0.8
    for a, b in quiet:  # 0.3 s ramps in and out of standing
        drive = drive * (1.0 - np.clip(np.minimum(te - a, b - te) / 0.3 + 1.0, 0.0, 1.0) * (te > a - 0.3) * (te < b + 0.3))
    C = len(chans)
    h = _carrier_fir(ref, emg_fs)
    white = rng.standard_normal((n + h.size - 1, C))
    carrier = signal.fftconvolve(white, h[:, None], mode="valid", axes=0)
    rms_ref = ref["raw_emg"]["rms_uv"]
    x = np.empty((n, C))
    for c, m in enumerate(chans):
        jitter = np.interp(psi_e, mid, rng.normal(0, 0.01, n_str))  # per-stride activation timing
        env = 0.02 + 0.98 * _lookup(env_t[m], (psi_e + params.timing_shift[c] + jitter) % 1.0)
        amp = rms_ref.get(m, 40.0) * params.gain[c] / math.sqrt(np.mean(env_t[m] ** 2))
        burst = np.zeros(n)
        for _ in range(rng.poisson(params.burst_rate_hz * duration_s)):  # gait-irrelevant bursts
            c0, w = rng.uniform(0, duration_s), rng.uniform(0.05, 0.3)
            i0, i1 = max(0, int((c0 - w / 2) * emg_fs)), min(n, int((c0 + w / 2) * emg_fs))
            if i1 > i0:
                burst[i0:i1] += rng.uniform(0.3, 1.0) * np.hanning(i1 - i0)
        x[:, c] = amp * (env * drive + burst) * carrier[:, c]
    # Cross-talk: neighbouring electrodes see a fraction of each other's muscle.
    pairs = [p for p in NEIGHBOURS if p[0] in chans and p[1] in chans]
    if pairs:
        src = x.copy()
        for (a, b), alpha in zip(pairs, params.crosstalk):
            ia, ib = chans.index(a), chans.index(b)
            x[:, ia] += alpha * src[:, ib]
            x[:, ib] += alpha * src[:, ia]
    # Motion artefact below 20 Hz: low-frequency drift plus a damped 5-15 Hz transient per heel strike.
    sos = signal.butter(2, 8.0, fs=emg_fs, output="sos")
    drift = signal.sosfilt(sos, rng.standard_normal((n, C)), axis=0)
    drift *= params.artefact_uv * 0.5 / (drift.std(axis=0) + 1e-12)
    hs = heel_strikes[(heel_strikes >= 0) & (heel_strikes < duration_s)]
    f_t, tau = rng.uniform(5, 15), 0.06
    tt = np.arange(int(0.3 * emg_fs)) / emg_fs
    kernel = np.exp(-tt / tau) * np.sin(2 * np.pi * f_t * tt)
    impulses = np.zeros(n)
    impulses[(hs * emg_fs).astype(int)] = 1.0
    transient = signal.fftconvolve(impulses, kernel)[:n]
    x += drift + params.artefact_uv * transient[:, None] * rng.uniform(0.3, 1.0, C)
    # Mains interference (50 Hz + 3rd harmonic) with per-channel amplitude, and baseline noise.
    if mains_hz:
        ph = rng.uniform(0, 2 * np.pi, C)
        a50 = params.mains_uv * rng.uniform(0.5, 1.5, C)
        x += a50 * np.sin(2 * np.pi * mains_hz * te[:, None] + ph)
        if 3 * mains_hz < emg_fs / 2:
            x += 0.2 * a50 * np.sin(2 * np.pi * 3 * mains_hz * te[:, None] + 2 * ph)
    x += rng.normal(0, params.noise_uv, (n, C))
    emg = (x * 1e-3).astype(np.float32)  # uV -> mV (as the UCI files)

    meta = {"generator": "gaitcast.data.synth", "generator_version": GENERATOR_VERSION, "seed": seed,
            "stride_s_mean": round(T, 4), "emd_s": round(emd, 4), "height_cm": params.height_cm,
            "weight_kg": params.weight_kg, "units": "mV", "mains_hz": mains_hz,
            "standing_pauses_s": [[round(a, 3), round(b, 3)] for a, b in sorted(quiet)]}
    return Recording(emg, emg_fs, angle, angle_fs, chans, params.name, f"v{speed_kmh:g}_t{trial + 1}",
                     speed_kmh, meta)


def generate(subjects: int = 10, speeds=DEFAULT_SPEEDS, trials: int = 4, duration_s: float = 60.0,
             channels=DEFAULT_CHANNELS, emg_fs: float = 1200.0, angle_fs: float = 60.0, seed: int = 0,
             mains_hz: float = 50.0, pauses: int = 0) -> Dataset:
    """A synthetic dataset of subjects x speeds x trials recordings (see the module docstring).

    Small fast default for tests: `generate(subjects=3, speeds=(3.0,), trials=2, duration_s=20, seed=0)`.
    `pauses` standing pauses (2-5 s each) are put into every trial (default none).
    """
    chans = check_channels(channels, "synth")
    speeds = tuple(float(s) for s in speeds)
    if not 1 <= subjects <= 999:
        raise ConfigError(f"subjects must be 1..999, got {subjects}")
    if trials < 1:
        raise ConfigError(f"trials must be >= 1, got {trials}")
    if not speeds or any(not 1.0 <= s <= 7.0 for s in speeds):
        raise ConfigError(f"walking speeds must be 1.0-7.0 km/h, got {list(speeds)}")
    if not duration_s >= 5:
        raise ConfigError(f"trial duration must be >= 5 s (a few strides), got {duration_s}")
    if not 200 <= emg_fs <= 10000:
        raise ConfigError(f"EMG rate must be 200-10000 Hz, got {emg_fs}")
    if not 20 <= angle_fs <= emg_fs:
        raise ConfigError(f"angle rate must be 20 Hz .. the EMG rate, got {angle_fs}")
    recs, subj = [], []
    for si in range(subjects):
        p = draw_subject(seed, si, chans)
        subj.append({k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(p).items()})
        for vi, v in enumerate(speeds):
            for t in range(trials):
                recs.append(generate_recording(p, v, t, duration_s, chans, emg_fs, angle_fs, seed,
                                               mains_hz, si, vi, pauses=pauses))
    manifest = {"meta": {"generator": "gaitcast.data.synth", "generator_version": GENERATOR_VERSION,
                         "seed": seed, "subjects": subjects, "speeds_kmh": list(speeds), "trials": trials,
                         "duration_s": duration_s, "channels": list(chans), "emg_fs": emg_fs,
                         "angle_fs": angle_fs, "mains_hz": mains_hz, "pauses": pauses,
                         "subject_params": subj}}
    return Dataset(recs, manifest)
