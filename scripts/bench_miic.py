#!/usr/bin/env python
"""Benchmark MIIC and trajectory generation on the paper's record (6 s at 50 kHz).

Prints the median wall time of one :meth:`MIICLearner.update` (300 000 samples: two rffts, the
guarded per-bin ratio, one irfft, errors and report) and of generating the desired trajectory.
Run: ``.venv/bin/python scripts/bench_miic.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nbvs_ros.core.control.miic import MIICConfig, MIICLearner  # noqa: E402
from nbvs_ros.core.control.trajectory import (  # noqa: E402
    band_limited_white_noise,
    log_chirp,
    multisine,
)
from nbvs_ros.core.model.rig import Sampling  # noqa: E402


def _median_s(fn, repeats: int) -> float:
    fn()  # warm-up (FFT plan caches, page faults)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    s = Sampling()
    n = s.n_samples
    print(
        f"record: {s.duration_s:g} s at {s.sample_rate_Hz:g} Hz = {n} samples, "
        f"cutoff {s.cutoff_Hz:g} Hz"
    )

    for name, gen in (
        ("band_limited_white_noise", band_limited_white_noise),
        ("multisine (200 log tones)", multisine),
        ("log_chirp", log_chirp),
    ):
        t = _median_s(gen, args.repeats)
        print(f"{name:28s} median {t * 1e3:8.2f} ms")

    z_d = band_limited_white_noise()
    gain = 0.65e-9
    rng = np.random.default_rng(0)
    f = np.fft.rfftfreq(n, 1.0 / s.sample_rate_Hz)
    G = gain / (1.0 + 1j * f / 1.27e3)
    learner = MIICLearner(
        z_d,
        MIICConfig(
            target_e2_percent=0.0,
            min_relative_improvement=0.0,
            max_iterations=10**9,
            raise_on_divergence=False,
        ),
        static_gain=gain,
    )
    u = learner.initial_input()
    z = np.fft.irfft(G * np.fft.rfft(u), n) + 3e-12 * rng.standard_normal(n)
    t = _median_s(lambda: learner.update(u, z), args.repeats)
    print(f"{'MIICLearner.update':28s} median {t * 1e3:8.2f} ms ({n / t / 1e6:.1f} M samples/s)")


if __name__ == "__main__":
    main()
