"""core.physics.at_rest: the record of a lever at rest against closed forms.

Truths: the sphere-plane van der Waals equilibrium K d = -H R / (6 (g + d)^2) solved here
as a cubic (numpy's roots, not the module's solver), the snap-in gap (9 H R / (8 K))^(1/3),
the rigid hard reference's deflection max(0, -s) at 0 V, the free lever's mean-square
photodiode signal 0.8174 k_B T / (K C_t^2) (Butt & Jaschke 1995) and white noise of the
runs' density sigma^2 f_AI / f_p.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.model.rig import Calibration
from nbvs_ros.core.physics.at_rest import (
    HOME_SURFACE,
    AtRest,
    plant_samples,
    record_at_rest,
    surface_at,
)
from nbvs_ros.core.physics.hysteresis import HysteresisParams
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator

K_B = 1.380649e-23  # J/K (SI, exact)
H, K, C_T = 1e-19, 0.08, 70e-9  # J, N/m, m/V
R = 57e-9  # the default paraboloid's radius (m)
COLD = AtRest(temperature_K=1e-12, hamaker_constant_J=H)  # thermal motion ~1e-18 m rms


def cubic_vdw_deflection(gap_m: float) -> float:
    """The stable root of K d = -H R / (6 (g + d)^2): t (1 - t)^2 = H R / (6 K g^3), d = -t g."""
    r = H * R / (6 * K * gap_m**3)
    roots = np.roots([1.0, -2.0, 1.0, -r])
    t = min(x.real for x in roots if abs(x.imag) < 1e-12 and 0 < x.real < 1 / 3)
    return -t * gap_m


def plant(surface_position_m: float, noise_V_rms: float = 0.0, surface="soft"):
    cfg = PlantConfig(
        noise_V_rms=noise_V_rms,
        surface_position_m=surface_position_m,
        calibration=Calibration(K, C_T),
        hysteresis=HysteresisParams((0.0,), (1.0,)),
        seed=3,
    )
    return PlantSimulator(cfg, surface)


@pytest.mark.parametrize("gap_m", [8e-9, 20e-9, 100e-9])
def test_a_free_tip_is_pulled_by_the_sphere_plane_vdw_force(gap_m):
    rec = record_at_rest(plant(gap_m), 0.0, 50e3, 2000, COLD)
    d = cubic_vdw_deflection(gap_m)
    assert rec.free and not rec.in_contact and not rec.snapped_in
    assert rec.gap_m == gap_m
    assert np.mean(rec.photodiode_V) == pytest.approx(d / C_T, rel=1e-6)
    assert K * d == pytest.approx(-H * R / (6 * (gap_m + d) ** 2), rel=1e-9)


def test_inside_the_snap_in_gap_the_tip_touches_the_surface():
    gap_star = (9 * H * R / (8 * K)) ** (1 / 3)
    gap = 0.95 * gap_star
    rec = record_at_rest(plant(gap), 0.0, 50e3, 1000, COLD)
    assert rec.snapped_in and rec.in_contact and rec.free
    assert "snapped in" in rec.describe()
    # pulled down by the whole gap, and no thermal motion (the tip rests on the surface)
    np.testing.assert_allclose(rec.photodiode_V, -gap / C_T, rtol=1e-12)
    # just outside: free, pulled by less than a third of the gap (the stable branch)
    out = record_at_rest(plant(1.05 * gap_star), 0.0, 50e3, 1000, COLD)
    assert not out.snapped_in and -1.05 * gap_star / 3 < np.mean(out.photodiode_V) * C_T < 0


def test_without_hamaker_a_free_record_is_thermal_motion_plus_noise():
    rate, n, sigma = 250e3, 400_000, 0.2e-3
    at_rest = AtRest(cantilever_resonance_Hz=30e3, cantilever_quality_factor=20.0)
    rec = record_at_rest(plant(1e-6, sigma), 0.0, rate, n, at_rest)
    expect = 0.8174 * K_B * 298.15 / (K * C_T**2) + sigma**2 * rate / 50e3
    rel = math.sqrt(2 * rate * 20.0 / (2 * math.pi * 30e3) / n)
    assert rec.free and not rec.in_contact
    assert abs(rec.photodiode_V.var() / expect - 1) < 4 * rel


def test_in_contact_on_the_rigid_reference_no_pull_no_thermal_motion():
    """Surface 20 nm above the tip's rest position: d = max(0, z_p - s) = 20 nm at 0 V."""
    rec = record_at_rest(plant(-20e-9, surface="hard"), 0.0, 10e3, 500, COLD)
    assert rec.in_contact and not rec.free and not rec.snapped_in
    np.testing.assert_allclose(rec.photodiode_V, 20e-9 / C_T, rtol=1e-9)


def test_sample_and_hold_and_the_noise_density_at_a_rate_above_the_plants():
    """At f_AI = 4 f_p without noise every plant sample shows 4 times; noise stays white."""
    p = plant(-20e-9, surface="hard")
    rec = record_at_rest(p, 0.0, 200e3, 4000, COLD)
    assert p.sample_index == 1 + plant_samples(4000, 200e3, 50e3) == 1 + 1000
    np.testing.assert_array_equal(rec.photodiode_V[::4], rec.photodiode_V[3::4])
    noisy = record_at_rest(plant(-20e-9, 1e-3, "hard"), 0.0, 200e3, 200_000, COLD)
    var = (1e-3) ** 2 * 200e3 / 50e3
    assert abs(noisy.photodiode_V.var() / var - 1) < 5 * math.sqrt(2 / 200_000)


def test_the_surface_under_the_tip_and_bad_values():
    assert surface_at(2.5e-3) == "hard" and surface_at(2.4e-3) == "soft"
    assert surface_at(1.0, hard_reference_x_m=2.0) == "soft" and HOME_SURFACE == "soft"
    with pytest.raises(ValueError, match="hamaker_constant_J"):
        AtRest(hamaker_constant_J=-1e-20)
    with pytest.raises(ValueError, match="temperature_K"):
        AtRest(temperature_K=0.0)
    with pytest.raises(ValueError, match="n_samples"):
        record_at_rest(plant(1e-6), 0.0, 1e3, 0, COLD)
