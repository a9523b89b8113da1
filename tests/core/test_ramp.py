"""The sensitivity ramp below ROS, on a simulated stage pressing a lever on a rigid reference.

Truth: on a rigid reference the lever deflects by the whole stage travel past contact, so the
photodiode reads V = V_free + (z - z_c) / C_t with the fake's C_t: the fitted InvOLS is the
inverse of that known slope, and the contact point is z_c.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.control.probe import ProbeCancelled, ProbeError
from nbvs_ros.core.control.ramp import RampConfig, RampPoint, sensitivity_ramp

K_T, C_T = 0.08, 70e-9  # N/m, m/V: the fake lever
Z_C = 100e-9  # m, the contact point an approach found
V_FREE = 0.3  # V


class RigidReference:
    """Stage z over a rigid reference at ``Z_C``; readings of the photodiode (V) with white
    noise of ``sem_V`` per reading."""

    def __init__(self, sem_V: float = 0.0, slope_C_m_per_V: float = C_T) -> None:
        self.sem_V, self.c = sem_V, slope_C_m_per_V
        self.z = 0.0
        self.moves: list[tuple[float, float]] = []
        self.rng = np.random.default_rng(3)

    def move_z(self, z_m: float, speed_m_per_s: float) -> float:
        self.moves.append((z_m, speed_m_per_s))
        self.z = z_m
        return z_m

    def read(self, label: str) -> tuple[float, float]:
        v = V_FREE + max(0.0, self.z - Z_C) / self.c
        if self.sem_V:
            v += self.sem_V * self.rng.standard_normal()
        return v, self.sem_V if self.sem_V else 1e-6


def test_invols_of_a_ramp_with_a_known_slope() -> None:
    """Moved from test_probe_hostile (over DDS, C_t within 2 %): here the exact slope."""
    rig = RigidReference(sem_V=0.2e-3)
    cfg = RampConfig()
    seen: list[RampPoint] = []
    res = sensitivity_ramp(rig.move_z, rig.read, (K_T, C_T), Z_C, cfg, feedback=seen.append)
    fit = res.require_fit()
    assert fit.sensitivity_m_per_V == pytest.approx(C_T, rel=0.02)
    assert abs(fit.sensitivity_m_per_V - C_T) < 4 * fit.sensitivity_stderr_m_per_V
    assert fit.contact_z_m == pytest.approx(Z_C, abs=1e-9)
    # the ramp starts start_above_m off contact, stops at max_force, goes back to its start
    start = Z_C - cfg.start_above_m
    assert rig.moves[0] == (start, cfg.speed_m_per_s) and rig.moves[-1] == rig.moves[0]
    assert rig.z == start
    forces = K_T * C_T * (res.photodiode_V - res.photodiode_V[0])
    assert forces[-1] >= cfg.max_force_N - 5 * K_T * C_T * 0.2e-3
    assert np.all(forces[:-1] < cfg.max_force_N + 5 * K_T * C_T * 0.2e-3)
    assert res.z_m.size < cfg.points  # stopped before the planned end (50 % margin)
    assert res.z_m.max() <= Z_C + 1.5 * cfg.max_force_N / K_T + 1e-15
    assert [p.point for p in seen] == list(range(1, res.z_m.size + 1))
    assert all(p.points == cfg.points for p in seen)


def test_the_fit_finds_the_true_sensitivity_not_the_one_held() -> None:
    """A sensor holding 85 nm/V on a lever read at 70 nm/V: the ramp measures 70 (the held
    value only plans the travel and the stop)."""
    rig = RigidReference(sem_V=0.0)
    res = sensitivity_ramp(rig.move_z, rig.read, (K_T, 85e-9), Z_C, RampConfig(points=60))
    assert res.require_fit().sensitivity_m_per_V == pytest.approx(C_T, rel=1e-9)


def test_a_ramp_that_never_touches_has_no_fit_but_its_points() -> None:
    rig = RigidReference()
    # the reference 2 um further than the approach said: the whole ramp is free
    res = sensitivity_ramp(rig.move_z, rig.read, (K_T, C_T), Z_C - 2e-6, RampConfig())
    assert res.fit is None and res.z_m.size == 40
    with pytest.raises(ProbeError, match="sensitivity fit of the force curve failed: the signal"):
        res.require_fit()


@pytest.mark.parametrize(
    ("fields", "expect"),
    [  # moved from test_probe_hostile (over DDS)
        (dict(max_force_N=math.nan), "max_force_n = nan"),
        (dict(max_force_N=math.inf), "max_force_n = inf"),
        (dict(max_force_N=-1e-9), "max_force_n = -1e-09"),
        (dict(max_force_N=1e-6), "force_limit_n = 5e-08 N; ask for at most 5e-08 N"),
        (dict(points=7), "points = 7 must lie in [8, 10000]"),
        (dict(points=10_001), "points = 10001 must lie in [8, 10000]"),
        (dict(points=2**32 - 1), "must lie in [8, 10000]"),
    ],
)
def test_hostile_goal_values_are_refused_before_anything_moves(fields, expect) -> None:
    rig = RigidReference()
    with pytest.raises(ProbeError) as err:
        cfg = RampConfig().with_goal(**fields)
        sensitivity_ramp(rig.move_z, rig.read, (K_T, C_T), Z_C, cfg)
    assert expect in str(err.value) and "\n" not in str(err.value), str(err.value)
    assert rig.moves == []


@pytest.mark.parametrize(
    ("surface", "contact", "expect"),
    [  # the order of steps (moved from test_probe_hostile over DDS)
        ("hard", None, "run /nbvs/approach on it first"),
        ("soft", Z_C, "needs the hard reference"),
        ("", Z_C, "over the unknown surface"),
    ],
)
def test_a_ramp_needs_an_approach_on_the_hard_reference(surface, contact, expect) -> None:
    rig = RigidReference()
    with pytest.raises(ProbeError, match=expect):
        sensitivity_ramp(rig.move_z, rig.read, (K_T, C_T), contact, surface=surface)
    assert rig.moves == []


def test_cancel_and_bad_calibration() -> None:
    rig = RigidReference()
    with pytest.raises(ProbeCancelled):
        sensitivity_ramp(rig.move_z, rig.read, (K_T, C_T), Z_C, cancelled=lambda: True)
    assert len(rig.moves) == 1  # moved to the start, then cancelled
    rig = RigidReference()
    with pytest.raises(ProbeError, match="must be finite and > 0"):
        sensitivity_ramp(rig.move_z, rig.read, (0.0, C_T), Z_C)
    assert rig.moves == []
