#!/usr/bin/env python
"""Three held-out-like cases through the whole in-process measurement (MIIC + hard replay +
analysis): h/R, the validity warnings, and the moduli with statistical and calibration
standard errors.

    .venv/bin/python scripts/trust_cases.py [--duration S]

Calibration uncertainties assumed for the budget (typical of a lab): K_t 10 % (thermal
noise), C_t 2 % (force curve on the hard reference), R 10 % (SEM of the tip), nu +-0.02.
"""

from __future__ import annotations

import argparse

import numpy as np

from nbvs_ros.core.control.measurement import simulate_measurement
from nbvs_ros.core.control.trajectory import band_limited_white_noise
from nbvs_ros.core.identification.analysis import (
    CalibrationInputs,
    FitOptions,
    analyze_deflections,
)
from nbvs_ros.core.identification.uncertainty import CalibrationUncertainty
from nbvs_ros.core.model.prony import PronySeries
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Calibration, Tip
from nbvs_ros.core.physics.plant import PlantConfig

CASES = {
    # The paper's PDMS (Table II, average column) on the paper's rig.
    "paper rig (PDMS, Table II)": TABLE_II_AVERAGE,
    # A polymer ~20x stiffer (e.g. a soft polyurethane): every compliance / 20.
    "stiff polymer (Table II / 20)": PronySeries(
        TABLE_II_AVERAGE.J0_per_Pa / 20,
        tuple(j / 20 for j in TABLE_II_AVERAGE.J_per_Pa),
        TABLE_II_AVERAGE.tau_s,
    ),
    # A three-term material of none of the paper's values.
    "three-term material": PronySeries(
        6.0e-6, (-1.8e-6, -1.2e-6, -1.5e-6), (1.0e-4, 1.5e-3, 1.2e-2)
    ),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=6.0, help="record length (s)")
    args = ap.parse_args()
    tip, cal = Tip(), Calibration()
    unc = CalibrationUncertainty(
        spring_constant_stderr_N_per_m=0.10 * cal.spring_constant_N_per_m,
        sensitivity_stderr_m_per_V=0.02 * cal.sensitivity_m_per_V,
        size_stderr=0.10 * tip.radius_m,
        poisson_ratio_stderr=0.02,
    )
    zd = band_limited_white_noise(duration_s=args.duration)
    for name, series in CASES.items():
        m = simulate_measurement(PlantConfig(prony=series, seed=0), zd, order=series.order)
        r = analyze_deflections(
            m.soft_photodiode_V,
            m.hard_photodiode_V,
            50_000.0,
            CalibrationInputs(cal, unc),
            tip,
            fit=FitOptions(order=series.order),
        )
        h = cal.sensitivity_m_per_V * (m.hard_photodiode_V - m.soft_photodiode_V)
        b = r.budget
        print(
            f"\n{name}: order {series.order}, mean h = {np.mean(h) * 1e9:.1f} nm, "
            f"h/R = {np.mean(h) / tip.radius_m:.2f}"
        )
        print("  warnings: " + (", ".join(w.code for w in r.warnings) or "none"))
        for label, true, got, stat, calib in (
            (
                "E(0)  ",
                series.instantaneous_modulus_Pa,
                r.instantaneous_modulus_Pa,
                r.instantaneous_modulus_stderr_Pa,
                b.instantaneous_modulus_calibration_stderr_Pa,
            ),
            (
                "E(inf)",
                series.relaxed_modulus_Pa,
                r.relaxed_modulus_Pa,
                r.relaxed_modulus_stderr_Pa,
                b.relaxed_modulus_calibration_stderr_Pa,
            ),
        ):
            print(
                f"  {label} = {got / 1e6:.4f} MPa (true {true / 1e6:.4f}, "
                f"{(got / true - 1) * 100:+.2f} %) +- {stat / 1e6:.4f} stat "
                f"({stat / got * 100:.2f} %) +- {calib / 1e6:.4f} calibration "
                f"({calib / got * 100:.1f} %)"
            )


if __name__ == "__main__":
    main()
