"""The thermal tune below ROS, on a synthetic SHO record of a simulated free lever.

Truths: the simulated Cantilever (K = 0.08 N/m, 30 kHz, Q 20) read through a static InvOLS
C_t, and the Butt-Jaschke closed form K = 0.8174 k_B T / (C_t^2 <V^2>).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.control.probe import ProbeError
from nbvs_ros.core.control.thermal_tune import ThermalTuneConfig, thermal_tune
from nbvs_ros.core.physics.cantilever import (
    BOLTZMANN_J_PER_K,
    Cantilever,
    thermal_photodiode_record,
)

LEVER = Cantilever(spring_constant_N_per_m=0.08, resonance_Hz=30e3, quality_factor=20.0)
C_T = 70e-9  # m/V
NOISE_V_PER_RTHZ = 3.16e-6
BUTT_JASCHKE = 0.8174


class FreeLever:
    """The rig's record of a free lever: its thermal motion plus white photodiode noise."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, float, int]] = []
        self.rng = np.random.default_rng(21)

    def acquire(self, label: str, rate_Hz: float, n: int) -> np.ndarray:
        self.calls.append((label, rate_Hz, n))
        v = thermal_photodiode_record(LEVER, C_T, rate_Hz, n, self.rng)
        return v + NOISE_V_PER_RTHZ * math.sqrt(rate_Hz / 2) * self.rng.standard_normal(n)


def test_thermal_tune_recovers_the_simulated_spring_constant() -> None:
    rig = FreeLever()
    stages: list[tuple[str, float]] = []
    cfg = ThermalTuneConfig()
    res = thermal_tune(rig.acquire, (C_T, 0.7e-9), cfg, feedback=lambda s, f: stages.append((s, f)))
    k = res.spring
    assert rig.calls == [("thermal", 250e3, 500_000)]  # the default: 2 s at 250 kHz
    assert stages == [("recording", 0.0), ("fitting", 0.5)]
    assert k.spring_constant_N_per_m == pytest.approx(0.08, rel=0.05)
    assert abs(k.spring_constant_N_per_m - 0.08) < 3 * k.stderr_N_per_m
    # the closed form on the fitted mean square, at the config's temperature
    truth = BUTT_JASCHKE * BOLTZMANN_J_PER_K * 298.15 / (C_T**2 * res.fit.mean_square_V2)
    assert k.spring_constant_N_per_m == pytest.approx(truth, rel=1e-3)
    assert k.relative_stderr_sensitivity == pytest.approx(0.02)
    assert k.relative_stderr_temperature == pytest.approx(0.5 / 298.15)
    assert res.fit.resonance_Hz == pytest.approx(30e3, rel=0.02)
    d = res.details()
    assert d["n_samples"] == 500_000 and d["sample_rate_Hz"] == 250e3
    assert d["temperature_stderr_K"] == 0.5
    assert "K_t = 0.08" in res.summary(0.065) or "K_t = 0.07" in res.summary(0.065)


def test_the_goal_temperature_scales_k() -> None:
    rig = FreeLever()
    cfg = ThermalTuneConfig(duration_s=1.0).with_goal(temperature_K=310.0)
    res = thermal_tune(rig.acquire, (C_T, 0.0), cfg)
    truth = BUTT_JASCHKE * BOLTZMANN_J_PER_K * 310.0 / (C_T**2 * res.fit.mean_square_V2)
    assert res.spring.spring_constant_N_per_m == pytest.approx(truth, rel=1e-3)
    assert res.spring.temperature_K == 310.0


@pytest.mark.parametrize(
    ("temperature", "sensitivity", "expect"),
    [  # moved from test_probe_hostile (over DDS)
        (math.nan, (C_T, 0.0), "temperature_k = nan"),
        (-300.0, (C_T, 0.0), "temperature_k = -300.0"),
        (1e6, (C_T, 0.0), "must lie in [1, 1000] K"),
        (0.0, (math.nan, 0.0), "sensitivity nan m/V"),
        (0.0, (-70e-9, 0.0), "sensitivity -7e-08 m/V"),
        (0.0, (math.inf, 0.0), "sensitivity inf m/V"),
        (0.0, (70e-9, -1e-9), "stderr -1e-09"),
        (0.0, (70e-9, math.nan), "stderr nan"),
        # a sensitivity no deflection sensor accepts (its range is [1e-12, 1e-3] m/V)
        (0.0, (1.0, 0.0), "sensitivity 1.0 m/V"),
    ],
)
def test_hostile_goal_values_are_refused_before_recording(temperature, sensitivity, expect):
    rig = FreeLever()
    with pytest.raises(ProbeError) as err:
        cfg = ThermalTuneConfig().with_goal(temperature_K=temperature)
        thermal_tune(rig.acquire, sensitivity, cfg)
    assert expect in str(err.value) and "\n" not in str(err.value), str(err.value)
    assert rig.calls == []


def test_a_thermal_tune_in_contact_is_refused() -> None:
    """Moved from test_probe_hostile (over DDS): a lever in contact has no free resonance."""
    rig = FreeLever()
    with pytest.raises(ProbeError, match="withdraw before a thermal tune"):
        thermal_tune(rig.acquire, (C_T, 0.0), in_contact=True)
    assert rig.calls == []


def test_a_record_without_a_resonance_fails_in_one_line() -> None:
    rng = np.random.default_rng(5)

    def white(_label: str, rate: float, n: int) -> np.ndarray:
        return 1e-3 * rng.standard_normal(n)

    with pytest.raises(ProbeError, match="^thermal tune fit failed: ") as err:
        thermal_tune(white, (C_T, 0.0), ThermalTuneConfig(duration_s=0.5))
    assert "\n" not in str(err.value)
