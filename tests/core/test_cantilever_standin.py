"""The stand-in core.cantilever (replaced on merge) against closed forms: the first-mode
thermal variance 0.971 kT / (K (1.09 C_t)^2) and the sphere-plane vdW equilibrium and
snap-in gap; and PlantSimulator's settable surface position (no reset)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.cantilever import (
    Cantilever,
    thermal_photodiode_record,
    van_der_waals_deflection_m,
)
from nbvs_ros.core.hysteresis import HysteresisParams
from nbvs_ros.core.plant import PlantConfig, PlantSimulator

KB = 1.380649e-23  # J/K (exact, SI 2019)


@pytest.mark.parametrize("rate_hz", [2e6, 50e3])  # above and below the 30 kHz resonance
def test_thermal_record_variance_is_the_first_mode_equipartition(rate_hz) -> None:
    lever = Cantilever(0.08, 30e3, 20.0, 298.15)
    c_t = 70e-9
    expect = 0.971 * KB * 298.15 / 0.08 / (1.09 * c_t) ** 2  # V^2
    rng = np.random.default_rng(1)
    v = np.concatenate([thermal_photodiode_record(lever, c_t, rate_hz, 400_000, rng)
                        for _ in range(5)])  # fmt: skip
    assert abs(np.mean(v)) < 1e-12
    # 5 records of >= 0.2 s with a 1.5 kHz line width: ~1.5 % standard error
    assert np.var(v) == pytest.approx(expect, rel=0.08)


def test_thermal_record_peaks_at_the_resonance() -> None:
    v = thermal_photodiode_record(Cantilever(0.1, 40e3, 50.0), 50e-9, 1e6, 2**18,
                                  np.random.default_rng(2))  # fmt: skip
    f = np.fft.rfftfreq(v.size, 1e-6)
    assert abs(f[np.argmax(np.abs(np.fft.rfft(v)))] - 40e3) < 2e3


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
