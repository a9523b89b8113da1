#!/usr/bin/env python
"""Benchmark of the science core for one 6 s record at 50 kHz (figures, not a test).

Prints the simulator's samples/s and real-time factor (M = 8), the time of one MIIC update and
the time of the analysis (spectrum + joint Prony fit + paper fit), each the median of
``--repeat`` runs in this process.  Usage: ``.venv/bin/python scripts/bench_core.py``.
"""

from __future__ import annotations

import argparse
import statistics
import time

from nbvs_ros.core.control.miic import MIICConfig, MIICLearner
from nbvs_ros.core.control.trajectory import band_limited_white_noise
from nbvs_ros.core.identification.analysis import FitOptions, analyze_deflections
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator, simulate_run


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    cfg = PlantConfig(seed=0)
    fs, n = cfg.sample_rate_Hz, int(6 * cfg.sample_rate_Hz)
    zd = band_limited_white_noise()
    u = 20.0 + (zd - zd.mean()) / 2e-10

    t0 = time.perf_counter()
    PlantSimulator(cfg).process(u[:100])
    print(f"numba warm-up (compile or cache load): {time.perf_counter() - t0:.2f} s")
    sim = PlantSimulator(cfg, "soft")
    t_sim = median_time(lambda: (sim.reset(), sim.process(u)), args.repeat)
    print(
        f"simulator, soft, M = {cfg.oversampling}: {t_sim * 1e3:.0f} ms per 6 s record = "
        f"{n / t_sim / 1e6:.2f} MS/s = {6.0 / t_sim:.1f}x real time"
    )

    learner = MIICLearner(
        zd,
        MIICConfig(max_iterations=1000, target_e2_percent=0.0),
        static_gain=2e-10,
        contact_offset_V=5.0,
    )
    soft = simulate_run(cfg, "soft", u)
    z = cfg.calibration.spring_constant_N_per_m * cfg.calibration.sensitivity_m_per_V
    z = z * soft.photodiode_V
    t_miic = median_time(lambda: learner.update(u, z), args.repeat)
    print(f"MIIC update ({n} samples): {t_miic * 1e3:.0f} ms")

    hard = simulate_run(cfg, "hard", u, run_index=1).photodiode_V
    t_fit = median_time(
        lambda: analyze_deflections(soft.photodiode_V, hard, fs, fit=FitOptions(order=4)),
        args.repeat,
    )
    t_auto = median_time(lambda: analyze_deflections(soft.photodiode_V, hard, fs), 1)
    print(
        f"analysis, order 4 (spectrum + joint + paper fit): {t_fit * 1e3:.0f} ms; "
        f"with order selection (BIC, n = 1..6): {t_auto * 1e3:.0f} ms"
    )


if __name__ == "__main__":
    main()
