#!/usr/bin/env python
"""Benchmark the simulated plant: JIT warm-up, then a 6 s, 50 kHz soft run at M = 8.

Prints the warm-up time and the median of 5 runs (samples/s and real-time factor).
Run: ``.venv/bin/python scripts/bench_plant.py [--oversampling M] [--repeats N]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator  # noqa: E402


def drive_V(n: int, fs: float, seed: int = 0) -> np.ndarray:
    """20 V preload + periodic band-limited (4.5 kHz) noise, 2.5 V rms."""
    X = np.fft.rfft(np.random.default_rng(seed).standard_normal(n))
    X[np.fft.rfftfreq(n, 1 / fs) > 4500.0] = 0
    X[0] = 0
    x = np.fft.irfft(X, n)
    return 20.0 + 2.5 * x / x.std()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--oversampling", type=int, default=8)
    ap.add_argument("--duration", type=float, default=6.0, help="record length (s)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    cfg = PlantConfig(oversampling=args.oversampling)
    fs = cfg.sample_rate_Hz
    n = int(round(args.duration * fs))
    u = drive_V(n, fs)

    t0 = time.perf_counter()
    PlantSimulator(cfg, "soft").process(u[:100])
    print(f"JIT warm-up (compile or load cache): {time.perf_counter() - t0:.3f} s")

    times = []
    for _ in range(args.repeats):
        plant = PlantSimulator(cfg, "soft")
        t0 = time.perf_counter()
        plant.process(u)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    rate = n / med
    print(
        f"soft run, {args.duration:g} s at {fs / 1e3:g} kHz, M = {cfg.oversampling}: "
        f"median {med * 1e3:.1f} ms over {args.repeats} runs, "
        f"{rate / 1e6:.2f} Msamples/s, {rate / fs:.1f}x real time, "
        f"{med / (n * cfg.oversampling) * 1e9:.1f} ns per substep"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
