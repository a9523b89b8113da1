"""The calibration table of ``nbvs calibrate`` / ``--calibrate`` on a minimal result dict.

Truths: the numbers written in by hand and their relative errors worked out by hand
(0.002 / 0.08 = 2.50 %, 0.7 / 70 = 1.000 %).
"""

from __future__ import annotations

from nbvs_ros.session.results import calibration_table


def _calibration(**over) -> dict:
    c = {
        "spring_constant_N_per_m": 0.08,
        "spring_constant_N_per_m_stderr": 0.002,
        "sensitivity_m_per_V": 70e-9,
        "sensitivity_m_per_V_stderr": 0.7e-9,
        "sensitivity_r_squared": 0.9999,
        "sensitivity_points": 17,
        "f0_Hz": 30e3,
        "f0_Hz_stderr": 150.0,
        "Q": 20.0,
        "Q_stderr": 0.5,
        "temperature_K": 298.15,
        "optical_lever_factor": 1.09,
        "thermal_fit_reduced_chi2": 1.03,
    }
    c.update(over)
    return c


def test_no_calibration_no_table() -> None:
    assert calibration_table({}) == ""
    assert calibration_table({"calibration": None}) == ""
    assert calibration_table({"calibration": {}}) == ""


def test_minimal_calibration_table_shows_values_uncertainties_and_applied() -> None:
    text = calibration_table({"calibration": _calibration(applied=False)})
    lines = text.splitlines()
    assert lines[0] == "" and lines[1].startswith("CANTILEVER CALIBRATION")
    k = next(ln for ln in lines if "spring constant K_t" in ln)
    assert "0.08 +- 0.002 N/m (2.50 %)" in k, k
    c = next(ln for ln in lines if "sensitivity C_t" in ln)
    assert "70 +- 0.7 nm/V (1.000 %)" in c and "R^2 0.999900 over 17 points" in c, c
    f = next(ln for ln in lines if "resonance f0" in ln)
    assert "30 +- 0.15 kHz" in f and "Q 20 +- 0.5" in f, f
    t = next(ln for ln in lines if "temperature" in ln)
    assert "298.15 K" in t and "1.0900" in t and "chi2 1.03" in t, t
    assert not any("approach" in ln for ln in lines)
    assert lines[-1] == "  applied to the deflection sensor: no"


def test_calibration_table_with_approach_and_applied() -> None:
    approach = {
        "contact_z_m": 1e-6,
        "final_z_m": 1.04e-6,
        "final_force_N": 3.2e-9,
        "overshoot_fraction": 0.0667,
        "steps": 12,
    }
    text = calibration_table({"calibration": _calibration(approach=approach, applied=True)})
    a = next(ln for ln in text.splitlines() if ln.strip().startswith("approach"))
    assert "contact at z = 1e-06 m, 3.2e-09 N after 12 steps (overshoot +6.7 %)" in a, a
    assert text.splitlines()[-1].endswith("yes")
