"""Finite hard-reference stiffness: the lever and the reference are springs in series."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.model.rig import Calibration
from nbvs_ros.core.physics.hysteresis import HysteresisParams
from nbvs_ros.core.physics.plant import PlantConfig, PlantSimulator
from nbvs_ros.core.physics.zdynamics import ZDynamics, ZMode


def _static(cfg: PlantConfig, volts: float, n: int = 20_000):
    plant = PlantSimulator(cfg, "hard")
    blk = plant.process(np.full(n, volts), return_internals=True)
    return blk.z_piezo_m[-1], blk.deflection_m[-1], blk.force_N[-1], blk.indentation_m[-1]


@pytest.mark.parametrize("k_h", [0.05, 0.5, 20.0])
def test_static_deflection_on_a_finite_reference_is_the_series_spring_closed_form(k_h) -> None:
    # Identity hysteresis, one well-damped mode: the static travel is exactly G_dc * u.
    g, k, u, z0 = 12e-9, 0.3, 4.0, -5e-9
    cfg = PlantConfig(
        hysteresis=HysteresisParams.none(),
        z_dynamics=ZDynamics(g, (ZMode(1.0, 3000.0, 0.7),)),
        calibration=Calibration(k, 50e-9),
        noise_V_rms=0.0,
        surface_position_m=z0,
        hard_reference_stiffness_N_per_m=k_h,
    )
    z, d, P, h = _static(cfg, u)
    delta = g * u - z0
    assert z == pytest.approx(g * u, rel=1e-9)
    assert d == pytest.approx(delta * k_h / (k + k_h), rel=1e-9)  # series springs
    assert P == pytest.approx(k * k_h / (k + k_h) * delta, rel=1e-9)
    assert h == pytest.approx(P / k_h, rel=1e-9)
    assert d + h == pytest.approx(delta, rel=1e-9)


def test_default_reference_is_rigid_and_out_of_contact_is_zero() -> None:
    cfg = PlantConfig(hysteresis=HysteresisParams.none(), noise_V_rms=0.0)
    assert cfg.hard_reference_stiffness_N_per_m == math.inf
    z, d, _P, h = _static(cfg, 3.0)
    assert d == pytest.approx(z, rel=1e-12) and h == 0.0
    soft_ref = PlantConfig(
        hysteresis=HysteresisParams.none(),
        noise_V_rms=0.0,
        surface_position_m=1e-6,
        hard_reference_stiffness_N_per_m=1.0,
    )
    assert _static(soft_ref, 3.0)[1:] == (0.0, 0.0, 0.0)  # not yet in contact


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), True])
def test_bad_hard_reference_stiffness_is_refused(bad) -> None:
    with pytest.raises(ValueError, match="hard_reference_stiffness_N_per_m"):
        PlantConfig(hard_reference_stiffness_N_per_m=bad)
