"""probe_controller: brings the tip to the surface and away, and calibrates the cantilever.

A thin adapter: the procedures are ROS-free core functions taking the rig as callables, and
this node wires them to the stage (``/nbvs/stage/move``, its latched ``/nbvs/stage/position``)
and the rig (``/nbvs/rig/acquire`` records), with the calibration the ``deflection_sensor``
holds at the time of the goal (read from its parameters, so the controller and the
measurement always agree on K_t and C_t).  Actions (feedback, cancel; one goal at a time;
refused while the learner learns or the driver plays a run, :mod:`.busy`):

* ``/nbvs/approach``: :func:`nbvs_ros.core.control.approach.approach` (``approach_*``
  parameters); the contact point is kept per surface for the ramp.
* ``/nbvs/calibrate_sensitivity``: :func:`nbvs_ros.core.control.ramp.sensitivity_ramp` on the
  hard reference (``ramp_*``, refused above ``force_limit_n``), the ramp published on
  ``/nbvs/calibration/force_curve``.
* ``/nbvs/thermal_tune``: :func:`nbvs_ros.core.control.thermal_tune.thermal_tune`
  (``thermal_*``, ``temperature_*``; the tip must be withdrawn), the record published as
  SignalBlocks on ``/nbvs/calibration/thermal``, the result latched on
  ``/nbvs/calibration/result``.
* ``/nbvs/withdraw``: lowers the stage z by ``withdraw_distance_m``.  Never refused for a
  session in progress (it is what a failing session calls); it waits for a goal in progress
  to end (cancel that first) and for a playing run to end (the stage moves between runs).

Every parameter default is a field of the core config dataclasses.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from nbvs_msgs.action import Approach, CalibrateSensitivity, ThermalTune, Withdraw
from nbvs_msgs.msg import CantileverCalibration, ForceCurve, SignalBlock
from rclpy.action import ActionServer
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ..core.control.approach import ApproachConfig, ApproachFeedback, approach
from ..core.control.probe import ProbeError, ProbeRig, WithdrawConfig, withdraw_target_z_m
from ..core.control.ramp import RampConfig, check_ramp_start, sensitivity_ramp
from ..core.control.thermal_tune import ThermalTuneConfig, thermal_tune
from ..graph import CALIBRATION_QOS, Topics
from ..ids import check_session_id
from .busy import BusyWatcher
from .guard import guarded_action
from .params import Param, core_kwargs, declare, field_param
from .probe_goals import ProbeGoals
from .probe_rig import ProbeRigLink, calibration_msg, force_curve_msg, thermal_blocks
from .runner import run_node


def _params(owner: object, *rows: tuple[str, str, str, str, float, float]) -> tuple[Param, ...]:
    """Parameters of the fields of config ``owner``: rows (ROS name prefix, field,
    description, unit, min, max); each default is the field's value."""
    return tuple(field_param(owner, f, d, u, lo, hi, prefix=pre) for pre, f, d, u, lo, hi in rows)


RIG_PARAMS = _params(
    ProbeRig(),
    ("", "sample_rate_Hz", "rate of the short photodiode records of approach and force curves",
     "Hz", 1.0, 1e8),
    ("", "record_samples", "samples of each deflection reading (approach, ramp)", "", 10, 10**6),
    ("rig_", "timeout_s", "longest wait for one stage move or record", "s", 0.1, 600.0),
)  # fmt: skip
APPROACH_PARAMS = _params(
    ApproachConfig(),
    ("approach_", "setpoint_N", "force at which an approach stops (the preload)", "N", 1e-13, 1e-5),
    ("approach_", "speed_m_per_s", "fastest z speed of an approach", "m/s", 1e-9, 1e-3),
    ("approach_", "max_step_m", "largest z step of an approach", "m", 1e-11, 1e-6),
    ("approach_", "overshoot_fraction",
     "largest allowed force overshoot, as a fraction of the setpoint", "", 0.01, 1.0),
    ("approach_", "max_travel_m", "z travel after which an approach without contact fails", "m",
     1e-9, 1e-3),
    ("", "force_limit_N", "an approach or ramp asking for more force is refused", "N", 1e-12, 1e-4),
)  # fmt: skip
RAMP_PARAMS = _params(
    RampConfig(),
    ("ramp_", "max_force_N", "highest force of a sensitivity ramp", "N", 1e-12, 1e-5),
    ("ramp_", "points", "points of a sensitivity ramp", "", 8, 10_000),
    ("ramp_", "start_above_m", "a ramp starts this far off the contact point (its free part)",
     "m", 1e-9, 1e-5),
)  # fmt: skip
THERMAL_PARAMS = _params(
    ThermalTuneConfig(),
    ("thermal_", "sample_rate_Hz", "rate of the thermal noise record", "Hz", 1e3, 1e8),
    ("thermal_", "duration_s", "length of the thermal noise record", "s", 0.01, 600.0),
    ("thermal_", "block_samples", "samples per published block", "", 100, 10**7),
    ("", "temperature_K", "temperature of the cantilever", "K", 1.0, 1000.0),
    ("", "temperature_stderr_K", "standard error of that temperature", "K", 0.0, 100.0),
)  # fmt: skip
WITHDRAW_PARAMS = _params(
    WithdrawConfig(), ("withdraw_", "distance_m", "z distance of a withdraw", "m", 1e-9, 1e-3)
)
PARAMS = RIG_PARAMS + APPROACH_PARAMS + RAMP_PARAMS + THERMAL_PARAMS + WITHDRAW_PARAMS


class ProbeController(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("probe_controller", **node_kwargs)
        self.p = declare(self, PARAMS)
        group = ReentrantCallbackGroup()
        self.goals = ProbeGoals(self, BusyWatcher(self, callback_group=group), group)
        self.rig = ProbeRigLink(
            self, group, lambda: self.config(ProbeRig, RIG_PARAMS), self.goals.check
        )
        qos = CALIBRATION_QOS.profile()
        self.pub_curve = self.create_publisher(ForceCurve, Topics.CAL_FORCE_CURVE, qos)
        self.pub_thermal = self.create_publisher(SignalBlock, Topics.CAL_THERMAL, qos)
        self.pub_result = self.create_publisher(CantileverCalibration, Topics.CAL_RESULT, qos)
        self.contact: dict[str, float] = {}  # the last approach's contact point per surface
        self.in_contact = False
        # each server's execute callback is a guarded method (tests/nodes/test_guard.py)
        exclusive, shared = self.goals.options(True), self.goals.options(False)
        self.servers = [
            ActionServer(self, Approach, Topics.APPROACH, self.execute_approach, **exclusive),
            ActionServer(
                self,
                CalibrateSensitivity,
                Topics.CALIBRATE_SENSITIVITY,
                self.execute_sensitivity,
                **exclusive,
            ),
            ActionServer(self, ThermalTune, Topics.THERMAL_TUNE, self.execute_thermal, **exclusive),
            ActionServer(self, Withdraw, Topics.WITHDRAW, self.execute_withdraw, **shared),
        ]
        self.get_logger().info(
            "ready: /nbvs/approach, /nbvs/calibrate_sensitivity, /nbvs/thermal_tune, /nbvs/withdraw"
        )

    def config(self, cls: type, params: tuple[Param, ...]) -> Any:
        """The core config ``cls`` from the parameters now (a refused value: ProbeError)."""
        return cls(**core_kwargs(cls, params, self.p))

    def before_shutdown(self) -> None:
        self.goals.shutdown()

    # -- the four actions ----------------------------------------------------------------
    @guarded_action("approach", Approach.Result)
    def execute_approach(self, handle):
        return self.goals.run_exclusive(handle, Approach.Result(), self._approach)

    def _approach(self, goal, result, handle) -> None:
        session = check_session_id(goal.session_id or "probe", "session_id")
        cfg = self.config(ApproachConfig, APPROACH_PARAMS).with_goal(
            goal.setpoint_n, goal.max_speed_m_per_s, goal.max_travel_m
        )
        if goal.surface and goal.surface not in ("soft", "hard"):
            raise ProbeError(f"approach surface {goal.surface!r} must be 'soft', 'hard' or ''")
        surface = self.rig.on_surface(goal.surface)
        K, C, _, _ = self.rig.calibration()

        def feedback(fb: ApproachFeedback) -> None:
            # the tip touches from here on, even if the goal ends (cancelled) before the
            # setpoint: a thermal tune must then be refused until a withdraw
            self.in_contact = self.in_contact or fb.in_contact
            handle.publish_feedback(
                Approach.Feedback(
                    z_m=fb.z_m,
                    force_n=fb.force_N,
                    fraction_of_travel=fb.fraction_of_travel,
                    in_contact=fb.in_contact,
                )
            )

        def read_force(label: str) -> tuple[float, float]:
            mean_V, sem_V = self.rig.reading(f"{session}-{label}")
            return K * C * mean_V, K * C * sem_V  # F = K_t C_t V (Eq. 6)

        res = approach(
            self.rig.move_z,
            read_force,
            K,
            self.rig.stage_z(),
            cfg,
            in_contact=self.in_contact,
            feedback=feedback,
            cancelled=self.goals.cancelled,
        )
        self.contact[surface] = res.contact_z_m
        self.in_contact = True
        result.contact_z_m, result.final_z_m = res.contact_z_m, res.final_z_m
        result.final_force_n, result.overshoot_fraction = res.final_force_N, res.overshoot_fraction
        result.steps = res.steps
        result.message = res.summary(
            f"on the {surface} surface" if surface else "at the stage position"
        )

    @guarded_action("calibrate_sensitivity", CalibrateSensitivity.Result)
    def execute_sensitivity(self, handle):
        return self.goals.run_exclusive(handle, CalibrateSensitivity.Result(), self._sensitivity)

    def _sensitivity(self, goal, result, handle) -> None:
        session = check_session_id(goal.session_id or "probe", "session_id")
        cfg = self.config(RampConfig, RAMP_PARAMS + APPROACH_PARAMS)
        cfg = cfg.with_goal(goal.max_force_n, goal.points)
        surface = self.rig.on_surface("hard", required=False)
        contact_z = check_ramp_start(surface, self.contact.get(surface))  # before any call
        K, C, _, _ = self.rig.calibration()

        def move_z(z_m: float, speed_m_per_s: float) -> float:
            self.in_contact = True  # the ramp presses on the surface until it is back at start
            return self.rig.move_z(z_m, speed_m_per_s)

        ramp = sensitivity_ramp(
            move_z,
            lambda label: self.rig.reading(f"{session}-{label}"),
            (K, C),
            contact_z,
            cfg,
            surface=surface,
            feedback=lambda pt: handle.publish_feedback(
                CalibrateSensitivity.Feedback(
                    point=pt.point, points=pt.points, z_m=pt.z_m, photodiode_v=pt.photodiode_V
                )
            ),
            cancelled=self.goals.cancelled,
        )
        self.in_contact = False
        curve = force_curve_msg(self, session, surface, ramp, self.config(ProbeRig, RIG_PARAMS))
        self.pub_curve.publish(curve)
        fit = ramp.require_fit()
        result.sensitivity_m_per_v = fit.sensitivity_m_per_V
        result.sensitivity_stderr_m_per_v = fit.sensitivity_stderr_m_per_V
        result.r_squared, result.residual_rms_v = fit.r_squared, fit.residual_rms_V
        result.contact_z_m, result.curve = fit.contact_z_m, curve
        result.message = (
            f"sensitivity C_t = {fit.sensitivity_m_per_V * 1e9:.4f} +- "
            f"{fit.sensitivity_stderr_m_per_V * 1e9:.4f} nm/V from {fit.n_points} of "
            f"{ramp.z_m.size} points (R^2 {fit.r_squared:.6f}; the sensor held {C * 1e9:.4g} nm/V)"
        )

    @guarded_action("thermal_tune", ThermalTune.Result)
    def execute_thermal(self, handle):
        return self.goals.run_exclusive(handle, ThermalTune.Result(), self._thermal)

    def _thermal(self, goal, result, handle) -> None:
        session = check_session_id(goal.session_id or "probe", "session_id")
        cfg = self.config(ThermalTuneConfig, THERMAL_PARAMS).with_goal(goal.temperature_k)
        K_nom, C, _, sC = self.rig.calibration()
        if goal.sensitivity_m_per_v:
            C, sC = goal.sensitivity_m_per_v, goal.sensitivity_stderr_m_per_v
        run_id = f"{session}-thermal"

        def acquire(_label: str, rate_Hz: float, n: int) -> np.ndarray:
            v = self.rig.acquire(run_id, rate_Hz, n)
            for blk in thermal_blocks(self, run_id, v, rate_Hz, cfg.block_samples):
                self.pub_thermal.publish(blk)
            return v

        tune = thermal_tune(
            acquire,
            (C, sC),
            cfg,
            in_contact=self.in_contact,
            feedback=lambda stage, done: handle.publish_feedback(
                ThermalTune.Feedback(stage=stage, fraction_done=done)
            ),
        )
        cal = calibration_msg(self, session, run_id, tune, K_nom)
        self.pub_result.publish(cal)
        result.calibration = cal
        result.message = tune.summary(K_nom)

    @guarded_action("withdraw", Withdraw.Result)
    def execute_withdraw(self, handle):
        # A goal in progress was cancelled by whoever asks for the withdraw; give it time.
        return self.goals.run_after_others(handle, Withdraw.Result(), self._withdraw)

    def _withdraw(self, goal, result, handle) -> None:
        # The session id is not checked: lifting the tip is always safe, and it is only a
        # label here (never a path).
        cfg = self.config(WithdrawConfig, WITHDRAW_PARAMS)
        z0 = self.rig.stage_z()
        target = withdraw_target_z_m(z0, goal.distance_m or cfg.distance_m)
        # the approach speed as a parameter: a withdraw must not depend on a valid approach
        speed = self.p["approach_speed_m_per_s"] * cfg.speed_factor
        z = self.rig.move_z_between_runs(target, speed)
        self.in_contact = False
        handle.publish_feedback(Withdraw.Feedback(z_m=z))
        result.z_m = z
        result.message = f"withdrawn: stage z from {z0:.5g} to {z:.5g} m"


def main() -> int:
    return run_node(ProbeController)


if __name__ == "__main__":
    raise SystemExit(main())
