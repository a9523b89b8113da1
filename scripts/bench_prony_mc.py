#!/usr/bin/env python3
"""Monte-Carlo benchmark of the Prony fits on Table II data at the paper's noise level.

One fixed band-limited white-noise force (preload 3 nN, 0.5 nN rms, 4.5 kHz, 6 s at 50 kHz)
and its exact periodic Lee-Radok response; each run adds fresh photodiode noise (0.5 mV rms on
the soft and on the hard run, C_t = 85 nm/V, K_t = 0.065 N/m), then Eq. 6-7 -> spectrum ->
joint fit (order 4) and the paper's separate fits.  Prints per parameter: observed relative
scatter, the Cramer-Rao bound (Fisher information of the group-averaged model at the truth
with the per-point noise variance), scatter/CRB (target <= 1.5), mean reported stderr /
observed scatter (target within 30 %), and the paper method's scatter.

    .venv/bin/python scripts/bench_prony_mc.py --runs 200
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from nbvs_ros.core.identification.compliance import (
    compliance_spectrum,
    force_from_deflection,
    indentation_from_deflections,
    three_halves_power,
)
from nbvs_ros.core.identification.prony_fit import _averaged_basis, _inputs_from, fit_prony
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration, Tip
from nbvs_ros.core.physics.synthetic import synthetic_record

NAMES = ["J0", "J1", "J2", "J3", "J4", "tau1", "tau2", "tau3", "tau4"]


def synth(series, fs, duration_s, cutoff_Hz, preload_N, rms_N, tip, seed):
    """Exact periodic force (N) and indentation (m), independent of the estimator."""
    return synthetic_record(
        series,
        fs=fs,
        duration_s=duration_s,
        cutoff_Hz=cutoff_Hz,
        preload_N=preload_N,
        rms_N=rms_N,
        tip=tip,
        seed=seed,
    )


def crb(spectrum, series, var) -> np.ndarray:
    """Cramer-Rao bound (covariance) of (J0, J_i, tau_i) for the group-averaged model."""
    inp = _inputs_from(spectrum, None, None, None)
    data = inp.floored(0.0)
    tau = np.asarray(series.tau_s)
    J = np.asarray(series.J_per_Pa)
    phi, dphi = _averaged_basis(data, tau)
    cols = np.concatenate([np.ones((phi.shape[0], 1)), phi, J * dphi / tau], axis=1)
    s = 1.0 / np.sqrt(var / 2.0)
    F = np.concatenate([s[:, None] * cols.real, s[:, None] * cols.imag])
    return np.linalg.inv(F.T @ F)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=150)
    ap.add_argument("--noise-V", type=float, default=0.5e-3)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    truth_s = TABLE_II_AVERAGE
    truth = np.r_[truth_s.J0_per_Pa, truth_s.J_per_Pa, truth_s.tau_s]
    tip, cal = Tip(), Calibration()
    fs = 50_000.0
    p, h = synth(truth_s, fs, args.duration, 4500.0, 3e-9, 0.5e-9, tip, args.seed)
    K, C = cal.spring_constant_N_per_m, cal.sensitivity_m_per_V
    d_soft, d_hard = p / (K * C), p / (K * C) + h / C
    rng = np.random.default_rng(args.seed + 1)

    est, sd, est_paper, values, variances = [], [], [], [], []
    t_spec = t_joint = t_paper = 0.0
    n_spikes = 0
    for _ in range(args.runs):
        ds = d_soft + rng.normal(0, args.noise_V, p.size)
        dh = d_hard + rng.normal(0, args.noise_V, p.size)
        t0 = time.perf_counter()
        F, Z = force_from_deflection(ds, cal), indentation_from_deflections(ds, dh, cal)
        sp = compliance_spectrum(F, three_halves_power(Z)[0], fs, tip.C1_per_sqrt_m)
        t1 = time.perf_counter()
        fj = fit_prony(sp, order=4)
        t2 = time.perf_counter()
        fp = fit_prony(sp, order=4, method="paper")
        t3 = time.perf_counter()
        t_spec, t_joint, t_paper = t_spec + t1 - t0, t_joint + t2 - t1, t_paper + t3 - t2
        n_spikes += sp.n_spikes
        s = fj.series
        est.append(np.r_[s.J0_per_Pa, s.J_per_Pa, s.tau_s])
        sd.append(np.r_[s.J0_stderr, s.J_stderr, s.tau_stderr])
        s = fp.series
        est_paper.append(np.r_[s.J0_per_Pa, s.J_per_Pa, s.tau_s])
        values.append(sp.value)
        variances.append(sp.variance)
    est, sd, est_paper = np.array(est), np.array(sd), np.array(est_paper)
    var_mean = np.mean(variances, axis=0)
    vals = np.array(values)
    var_emp = np.var(vals.real, axis=0, ddof=1) + np.var(vals.imag, axis=0, ddof=1)
    bound = np.sqrt(np.diag(crb(sp, truth_s, var_mean)))

    scatter = est.std(axis=0, ddof=1)
    scatter_p = est_paper.std(axis=0, ddof=1)
    bias = est.mean(axis=0) - truth
    print(
        f"{args.runs} runs, noise {args.noise_V * 1e3:g} mV per run, {args.duration:g} s "
        f"record, {len(sp)} spectrum points, spikes flagged in total: {n_spikes}"
    )
    ratio = var_mean / var_emp
    print(
        f"per-point variance: estimated / empirical, median {np.median(ratio):.3f} "
        f"(10-90 %: {np.percentile(ratio, 10):.2f}-{np.percentile(ratio, 90):.2f})"
    )
    print(
        f"{'param':<6}{'truth':>11}{'bias %':>9}{'scatter %':>11}{'CRB %':>9}"
        f"{'scat/CRB':>10}{'sd/scat':>9}{'paper scat %':>14}{'paper/joint':>12}"
    )
    for i, name in enumerate(NAMES):
        rel = 100.0 / abs(truth[i])
        print(
            f"{name:<6}{truth[i]:>11.3e}{bias[i] * rel:>9.4f}{scatter[i] * rel:>11.4f}"
            f"{bound[i] * rel:>9.4f}{scatter[i] / bound[i]:>10.2f}"
            f"{sd[:, i].mean() / scatter[i]:>9.2f}{scatter_p[i] * rel:>14.4f}"
            f"{scatter_p[i] / scatter[i]:>12.2f}"
        )
    e0 = 1.0 / (est[:, 0] + est[:, 1:5].sum(axis=1))
    einf = 1.0 / est[:, 0]
    print(
        f"instantaneous modulus: scatter {100 * e0.std() * truth_s.J_instantaneous_per_Pa:.4f} "
        f"%, relaxed modulus: scatter {100 * einf.std() * truth_s.J0_per_Pa:.4f} %"
    )
    n = args.runs
    print(
        f"time per run: spectrum {1e3 * t_spec / n:.1f} ms, joint fit {1e3 * t_joint / n:.1f} "
        f"ms, paper fit {1e3 * t_paper / n:.1f} ms"
    )


if __name__ == "__main__":
    main()
