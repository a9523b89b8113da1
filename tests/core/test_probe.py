"""Approach rules against their closed forms and a simulated approach onto series springs;
the withdraw target and a reading's mean and standard error."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.control.probe import (
    ProbeError,
    contact_point_z_m,
    contact_threshold_N,
    mean_and_sem,
    next_approach_step_m,
    withdraw_target_z_m,
)


def test_step_out_of_contact_is_the_force_budget() -> None:
    # 0.5 * 0.2 * 10 nN / 0.1 N/m = 10 nm
    assert next_approach_step_m(0.0, 10e-9, 0.1, False, 50e-9) == pytest.approx(10e-9)
    assert next_approach_step_m(0.0, 10e-9, 0.1, False, 5e-9) == pytest.approx(5e-9)
    assert next_approach_step_m(0.0, 10e-9, 0.1, False, 50e-9, 0.5) == pytest.approx(25e-9)


def test_step_in_contact_closes_half_the_gap_within_bounds() -> None:
    # 0.5 * (10 - 9) nN / 0.1 N/m = 5 nm, below the 10 nm bound
    assert next_approach_step_m(9e-9, 10e-9, 0.1, True, 50e-9) == pytest.approx(5e-9)
    # far from the setpoint: capped by the bound 10 nm
    assert next_approach_step_m(1e-9, 10e-9, 0.1, True, 50e-9) == pytest.approx(10e-9)
    # very close: the minimum step
    assert next_approach_step_m(9.99e-9, 10e-9, 0.1, True, 50e-9) == pytest.approx(0.2e-9)
    # at or above the setpoint: stop
    assert next_approach_step_m(10e-9, 10e-9, 0.1, True, 50e-9) == 0.0
    assert next_approach_step_m(12e-9, 10e-9, 0.1, True, 50e-9) == 0.0


@pytest.mark.parametrize("k_true_over_nominal", [0.5, 1.0, 1.5, 2.0])
@pytest.mark.parametrize("sample_stiffness_N_per_m", [np.inf, 0.05])
def test_overshoot_stays_bounded_for_up_to_twice_the_nominal_stiffness(
    k_true_over_nominal: float, sample_stiffness_N_per_m: float
) -> None:
    k_nom, setpoint, eps, min_step = 0.1, 10e-9, 0.2, 0.2e-9
    k_true = k_true_over_nominal * k_nom
    k_series = (
        k_true
        if np.isinf(sample_stiffness_N_per_m)
        else (k_true * sample_stiffness_N_per_m / (k_true + sample_stiffness_N_per_m))
    )
    threshold = contact_threshold_N(0.0, setpoint)
    z, surface = 0.0, 333.3e-9
    peak = 0.0
    for _ in range(10_000):
        force = k_series * max(0.0, z - surface)
        peak = max(peak, force)
        step = next_approach_step_m(force, setpoint, k_nom, force >= threshold, 30e-9, eps)
        if step == 0.0:
            break
        z += step
    else:
        pytest.fail("approach did not finish")
    assert force >= setpoint
    assert peak <= setpoint + k_series * min_step + 1e-18
    assert peak <= setpoint * (1 + eps)


def test_step_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="setpoint_N"):
        next_approach_step_m(0.0, 0.0, 0.1, False, 1e-9)
    with pytest.raises(ValueError, match="spring_constant_N_per_m"):
        next_approach_step_m(0.0, 1e-9, -0.1, False, 1e-9)
    with pytest.raises(ValueError, match="overshoot_fraction"):
        next_approach_step_m(0.0, 1e-9, 0.1, False, 1e-9, 1.5)
    with pytest.raises(ValueError, match="force_N"):
        next_approach_step_m(float("nan"), 1e-9, 0.1, True, 1e-9)


def test_contact_threshold() -> None:
    assert contact_threshold_N(1e-10, 10e-9) == pytest.approx(5e-10)  # 5 % of setpoint
    assert contact_threshold_N(3e-10, 10e-9) == pytest.approx(1.5e-9)  # 5 sigma
    with pytest.raises(ValueError, match="noise_N"):
        contact_threshold_N(-1.0, 1e-9)


def test_contact_point_from_the_force_line() -> None:
    rng = np.random.default_rng(1)
    z = np.linspace(0.0, 100e-9, 101)
    z0, k = 61.5e-9, 0.08
    force = k * np.clip(z - z0, 0.0, None) + 2e-12 * rng.standard_normal(z.size)
    assert contact_point_z_m(z, force, 0.2e-9) == pytest.approx(z0, abs=0.2e-9)
    # one point in contact: the last free point
    force1 = np.zeros(10)
    force1[-1] = 1e-9
    z1 = np.arange(10) * 1e-9
    assert contact_point_z_m(z1, force1, 0.5e-9) == pytest.approx(8e-9)
    # no contact at all: the last z
    assert contact_point_z_m(z1, np.zeros(10), 0.5e-9) == pytest.approx(9e-9)
    with pytest.raises(ValueError, match="equal length"):
        contact_point_z_m(z1, np.zeros(9), 0.5e-9)
    with pytest.raises(ValueError, match="threshold_N"):
        contact_point_z_m(z1, np.zeros(10), 0.0)


def test_withdraw_target_and_its_refusals() -> None:
    """The withdraw distances moved from test_probe_hostile (over DDS)."""
    assert withdraw_target_z_m(0.0, 1e-6) == pytest.approx(-1e-6, abs=1e-18)
    assert withdraw_target_z_m(-1e-6, 1e-6) == pytest.approx(-2e-6, abs=1e-18)
    for distance, expect in (
        (float("nan"), "distance_m = nan"),
        (-1e-6, "distance_m = -1e-06"),
        (float("inf"), "distance_m = inf"),
        (1.0, "must lie in (0, 1e-3] m"),
    ):
        with pytest.raises(ProbeError) as err:
            withdraw_target_z_m(0.0, distance)
        assert expect in str(err.value) and "\n" not in str(err.value)


def test_a_reading_is_the_mean_and_its_standard_error() -> None:
    mean, sem = mean_and_sem([1.0, 2.0, 3.0, 6.0])
    # mean 3, sample std sqrt(((-2)^2 + 1 + 0 + 9) / 3) = sqrt(14 / 3), sem = std / 2
    assert mean == 3.0 and sem == pytest.approx(math.sqrt(14 / 3) / 2)
    with pytest.raises(ProbeError, match="record again"):
        mean_and_sem([1.0])
    with pytest.raises(ProbeError, match="record again"):
        mean_and_sem([1.0, float("nan")])
