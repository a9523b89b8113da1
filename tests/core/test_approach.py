"""The approach procedure below ROS, on a simulated stage and lever pressing a simulated sample.

Truths: the fake rig's surface position and stiffnesses.  A lever of stiffness K on a linear
sample k_c is a series spring k_s = K k_c / (K + k_c): the force is k_s (z - z_s) past the
surface, so the force line meets zero at the surface z_s exactly; a Hertz sample (the
simulated soft sample: Table II J0 through the paper's tip) follows the static equilibrium
of :func:`~nbvs_ros.core.physics.contact.static_indentation_m`.  The step rule bounds the
overshoot by eps F_sp (and the in-contact floor step by k_s s_min).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nbvs_ros.core.control.approach import ApproachConfig, ApproachFeedback, approach
from nbvs_ros.core.control.probe import ProbeCancelled, ProbeError
from nbvs_ros.core.model.rig import TABLE_II_AVERAGE, Tip
from nbvs_ros.core.physics.contact import static_indentation_m

K_T = 0.08  # N/m, the lever
SETPOINT = 3e-9  # N
MIN_STEP = 0.2e-9  # m, next_approach_step_m's default floor


class FakeRig:
    """A stage z under a lever whose tip sits ``surface_m`` above the sample at z = 0.

    ``contact``: "rigid", a linear stiffness (N/m), or "hertz" (the simulated soft sample).
    Readings are the lever force K d (N) plus Gaussian noise of ``noise_N`` per reading,
    reported with that standard error; every move and reading is logged.
    """

    def __init__(self, surface_m: float, contact: str | float = "rigid", noise_N: float = 0.0):
        self.surface_m, self.contact, self.noise_N = surface_m, contact, noise_N
        self.z = 0.0
        self.moves: list[tuple[float, float]] = []
        self.reads: list[str] = []
        self.rng = np.random.default_rng(7)
        self.offset_N = 2e-9  # the photodiode's free level, as a force: the approach zeroes it

    def move_z(self, z_m: float, speed_m_per_s: float) -> float:
        self.moves.append((z_m, speed_m_per_s))
        self.z = z_m
        return z_m

    def force_N(self, z_m: float) -> float:
        delta = z_m - self.surface_m  # stage travel past first contact
        if delta <= 0:
            return 0.0
        if self.contact == "rigid":
            return K_T * delta
        if self.contact == "hertz":
            tip = Tip()
            h = static_indentation_m(delta, K_T, TABLE_II_AVERAGE.J0_per_Pa, tip.C1_per_sqrt_m)
            return K_T * (delta - h)
        kc = float(self.contact)
        return K_T * kc / (K_T + kc) * delta

    def read(self, label: str) -> tuple[float, float]:
        self.reads.append(label)
        noise = self.noise_N * self.rng.standard_normal() if self.noise_N else 0.0
        return self.offset_N + self.force_N(self.z) + noise, self.noise_N


@pytest.mark.parametrize("contact", ["rigid", 0.02, 1.0])
def test_linear_contact_stops_at_the_setpoint_and_finds_the_surface(contact) -> None:
    rig = FakeRig(100e-9, contact)
    cfg = ApproachConfig(setpoint_N=SETPOINT)
    seen: list[ApproachFeedback] = []
    res = approach(rig.move_z, rig.read, K_T, 0.0, cfg, feedback=seen.append)
    k_s = K_T if contact == "rigid" else K_T * contact / (K_T + contact)
    # stopped at the setpoint, within the overshoot bound of the step rule
    assert res.final_force_N >= SETPOINT
    assert res.final_force_N <= SETPOINT * (1 + cfg.overshoot_fraction)
    assert res.final_force_N <= SETPOINT + k_s * MIN_STEP + 1e-18
    # the force is the fake's series spring at the final z (zeroed on the free reading)
    assert res.final_force_N == pytest.approx(k_s * (res.final_z_m - 100e-9), rel=1e-9)
    assert 0.0 <= res.overshoot_fraction <= 0.2
    # the line through the contact points meets zero at the surface
    assert res.contact_z_m == pytest.approx(100e-9, abs=1e-12)
    # every move at the approach speed, forward, at most the largest step; out of contact at
    # most the force budget (1/2) eps F_sp / K
    zs = [z for z, _ in rig.moves]
    assert all(s == cfg.speed_m_per_s for _, s in rig.moves)
    steps = np.diff([0.0, *zs])
    assert np.all(steps > 0) and np.all(steps <= cfg.max_step_m + 1e-21)
    free = np.array(zs) <= 100e-9
    assert np.all(steps[free] <= 0.5 * 0.2 * SETPOINT / K_T + 1e-21)
    assert res.steps == len(rig.moves) == len(seen) == len(rig.reads) - 1
    assert rig.reads[0] == "approach-0" and rig.reads[-1] == f"approach-{res.steps}"
    assert seen[-1].in_contact and not seen[0].in_contact
    assert seen[-1].fraction_of_travel == pytest.approx(res.final_z_m / cfg.max_travel_m)
    assert "overshoot" in res.summary("on the hard surface")


def test_hertz_sample_contact_point_within_20_nm() -> None:
    """The simulated soft sample (a Hertz contact bends the force line up) with read noise:
    the contact point from the early loading lies within 20 nm of the surface (as sim_plant's
    does over DDS)."""
    rig = FakeRig(1e-6, "hertz", noise_N=0.5e-12)
    res = approach(rig.move_z, rig.read, K_T, 0.0, ApproachConfig(setpoint_N=SETPOINT))
    assert res.contact_z_m == pytest.approx(1e-6, abs=20e-9)
    assert SETPOINT <= res.final_force_N <= 1.2 * SETPOINT
    assert res.final_force_N == pytest.approx(rig.force_N(res.final_z_m), abs=5e-12)


def test_a_goal_speed_only_lowers_the_approach_speed() -> None:
    base = ApproachConfig()
    assert base.with_goal(max_speed_m_per_s=1.0).speed_m_per_s == base.speed_m_per_s
    assert base.with_goal(max_speed_m_per_s=1e-7).speed_m_per_s == 1e-7
    assert base.with_goal().setpoint_N == base.setpoint_N == 3e-9
    assert base.with_goal(setpoint_N=5e-9, max_travel_m=1e-6).max_travel_m == 1e-6


def test_no_surface_within_the_travel_goes_back_and_fails() -> None:
    """Moved from test_probe_controller (over DDS): the message and the stage back at z0."""
    rig = FakeRig(20e-6)
    cfg = ApproachConfig(max_travel_m=2e-6, max_step_m=50e-9)
    with pytest.raises(ProbeError) as err:
        approach(rig.move_z, rig.read, K_T, 0.0, cfg)
    text = str(err.value)
    assert "no surface within 2e-06 m" in text and "went back" in text, text
    assert "\n" not in text
    assert rig.z == 0.0 and rig.moves[-1] == (0.0, cfg.speed_m_per_s)
    assert max(z for z, _ in rig.moves) <= 2e-6


def test_cancel_stops_before_the_next_step() -> None:
    rig = FakeRig(100e-9)
    polls = []

    def cancelled() -> bool:
        polls.append(1)
        return len(polls) > 3

    with pytest.raises(ProbeCancelled, match="cancelled"):
        approach(rig.move_z, rig.read, K_T, 0.0, ApproachConfig(), cancelled=cancelled)
    assert len(rig.moves) == 3 and rig.z > 0  # no move back: a cancel stops where it is


#: Hostile goal values (moved from test_probe_hostile over DDS): refused in one line.
HOSTILE_GOALS = [
    (dict(setpoint_N=math.nan), "setpoint_n = nan"),
    (dict(setpoint_N=math.inf), "setpoint_n = inf"),
    (dict(setpoint_N=-1e-9), "setpoint_n = -1e-09"),
    (dict(max_speed_m_per_s=math.nan), "max_speed_m_per_s = nan"),
    (dict(max_speed_m_per_s=-1e-6), "max_speed_m_per_s = -1e-06"),
    (dict(max_travel_m=math.nan), "max_travel_m = nan"),
    (dict(max_travel_m=-1e-6), "max_travel_m = -1e-06"),
    (dict(max_travel_m=math.inf), "max_travel_m = inf"),
    (dict(max_travel_m=1.0), "max_travel_m = 1.0 must lie in (0, 1e-3]"),
    # a huge setpoint would press the tip far beyond the force limit: refused, limit named
    (dict(setpoint_N=1e-3), "force_limit_n = 5e-08 N"),
]


@pytest.mark.parametrize(("fields", "expect"), HOSTILE_GOALS)
def test_hostile_goal_values_are_refused_before_anything_moves(fields, expect) -> None:
    rig = FakeRig(100e-9)
    with pytest.raises(ProbeError) as err:
        cfg = ApproachConfig().with_goal(**fields)
        approach(rig.move_z, rig.read, K_T, 0.0, cfg)
    assert expect in str(err.value) and "\n" not in str(err.value), str(err.value)
    assert rig.moves == [] and rig.reads == []  # nothing moved, nothing read


def test_an_approach_in_contact_is_refused() -> None:
    """Started in contact the force would be zeroed while pressing: it would press on by
    another setpoint."""
    rig = FakeRig(100e-9)
    with pytest.raises(ProbeError, match="withdraw before approaching again"):
        approach(rig.move_z, rig.read, K_T, 0.0, in_contact=True)
    assert rig.moves == [] and rig.reads == []


def test_bad_settings_and_stiffness_are_refused() -> None:
    with pytest.raises(ProbeError, match="overshoot_fraction = 1.5"):
        ApproachConfig(overshoot_fraction=1.5)
    with pytest.raises(ProbeError, match="max_step_m = 0"):
        ApproachConfig(max_step_m=0.0)
    rig = FakeRig(100e-9)
    with pytest.raises(ProbeError, match="spring_constant_n_per_m"):
        approach(rig.move_z, rig.read, math.nan, 0.0)
    assert rig.moves == []
