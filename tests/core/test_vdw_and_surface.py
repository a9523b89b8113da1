"""core.physics.cantilever's sphere-plane vdW equilibrium and snap-in gap against the closed forms
(written against the agreed interface, before the module existed), and PlantSimulator's
settable surface position (no reset)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.physics.cantilever import van_der_waals_deflection_m
from nbvs_ros.core.physics.hysteresis import HysteresisParams
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator

KB = 1.380649e-23  # J/K (exact, SI 2019)


def test_vdw_deflection_solves_the_sphere_plane_equilibrium() -> None:
    h, r, k = 1e-19, 20e-9, 0.08
    d_star = (h * r / (3 * k)) ** (1 / 3)  # force gradient H R / (3 D^3) = K
    gap = 3 * d_star
    d = van_der_waals_deflection_m(gap, h, r, k)
    assert d is not None and d < 0
    assert k * d == pytest.approx(-h * r / (6 * (gap + d) ** 2), rel=1e-9)
    assert van_der_waals_deflection_m(1.51 * d_star, h, r, k) is not None
    assert van_der_waals_deflection_m(1.49 * d_star, h, r, k) is None  # snapped in
    assert van_der_waals_deflection_m(gap, 0.0, r, k) == 0.0


def test_moving_the_surface_keeps_the_plant_state() -> None:
    """Rigid hard reference, identity hysteresis: d = max(z_p - s, 0) (s = surface position)."""
    cfg = PlantConfig(noise_V_rms=0.0, surface_position_m=1e-6,
                      hysteresis=HysteresisParams((0.0,), (1.0,)))  # fmt: skip
    plant = PlantSimulator(cfg, "hard")
    free = plant.process(np.zeros(100), return_internals=True)
    assert np.all(free.deflection_m == 0.0)
    plant.surface_position_m = -20e-9  # sample raised by 1.02 um: 20 nm into contact at 0 V
    assert plant.sample_index == 100  # no reset: time goes on
    blk = plant.process(np.zeros(100), return_internals=True)
    assert blk.deflection_m[-1] == pytest.approx(20e-9, rel=1e-12)
    assert cfg.surface_position_m == 1e-6  # the config is untouched
    with pytest.raises(ValueError, match="finite"):
        plant.surface_position_m = math.nan
