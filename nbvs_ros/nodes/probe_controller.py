"""probe_controller: brings the tip to the surface and away, and calibrates the cantilever.

Actions (each with feedback and cancel; one goal at a time; refused while the learner
learns or the driver plays a run, since the rig is then in use by a session step):

* ``/nbvs/approach`` (Approach): raises the stage z (``/nbvs/stage/move``) in steps at most
  ``approach_speed_m_per_s`` fast, reads the deflection after each step with a short
  photodiode record (``/nbvs/rig/acquire``) and stops when the force reaches the setpoint
  (default ``approach_setpoint_n``, the trajectory's default preload).  The step rule
  (:func:`nbvs_ros.core.control.probe.next_approach_step_m`) keeps the overshoot within
  ``approach_overshoot_fraction`` of the setpoint; the contact point is where the force
  line crosses zero.  No contact within ``approach_max_travel_m`` fails the goal and
  returns the stage to where it started.
* ``/nbvs/calibrate_sensitivity`` (CalibrateSensitivity): a quasi-static force-distance
  ramp on the hard reference from ``ramp_start_above_m`` off the contact point up to
  ``ramp_max_force_n`` (refused above ``force_limit_n``); InvOLS C_t from a line fit of its
  contact part (:func:`nbvs_ros.core.calibration.sensitivity.fit_force_curve`).  The ramp is
  published
  on ``/nbvs/calibration/force_curve``; the stage returns to the ramp's start.
* ``/nbvs/thermal_tune`` (ThermalTune): the tip must be withdrawn; a free-cantilever noise
  record at ``thermal_sample_rate_hz`` for ``thermal_duration_s`` (published as
  SignalBlocks on ``/nbvs/calibration/thermal``), its Welch PSD, an SHO + white-floor fit
  and K_t = chi k_B T / (C_t^2 <V^2>) with the first mode's optical-lever factor
  (:mod:`nbvs_ros.core.calibration.thermal`).  The result is latched on
  ``/nbvs/calibration/result``.
* ``/nbvs/withdraw`` (Withdraw): lowers the stage z by ``withdraw_distance_m``.  Never
  refused for a session in progress (it is what a failing session calls); it waits for a
  goal in progress to end (cancel that first).

Deflection and force come from the photodiode volts with the calibration the
``deflection_sensor`` holds at the time of the goal (read from its parameters), so the
controller and the measurement always agree on K_t and C_t.
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus, GoalStatusArray
from geometry_msgs.msg import PointStamped
from nbvs_msgs.action import Approach, CalibrateSensitivity, ThermalTune, Withdraw
from nbvs_msgs.msg import CantileverCalibration, ForceCurve, SignalBlock
from nbvs_msgs.srv import AcquireSignal, MoveStage
from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from ..core.calibration.sensitivity import SensitivityFitError, fit_force_curve
from ..core.calibration.thermal import ThermalFitError, fit_sho, spring_constant, thermal_psd
from ..core.control.probe import contact_point_z_m, contact_threshold_N, next_approach_step_m
from ..core.control.trajectory import DEFAULT_PRELOAD_N
from ..core.model.rig import ROOM_TEMPERATURE_K, Sampling
from ..errors import NbvsError
from ..graph import ACTION_STATUS_QOS, CALIBRATION_QOS, FEEDBACK_QOS, LATCHED_QOS, Topics
from ..ids import check_session_id
from ..waiting import wait_future, wait_until
from .actions import RESULT_TIMEOUT_S
from .guard import guarded_action
from .params import Param, declare
from .runner import run_node

_S = Sampling()
PARAMS = (
    Param(
        "sample_rate_hz",
        _S.sample_rate_Hz,
        "rate of the short photodiode records of approach and force curves",
        "Hz",
        1.0,
        1e8,
    ),
    Param(
        "approach_setpoint_n",
        DEFAULT_PRELOAD_N,
        "force at which an approach stops (the preload)",
        "N",
        1e-13,
        1e-5,
    ),
    Param("approach_speed_m_per_s", 2e-6, "fastest z speed of an approach", "m/s", 1e-9, 1e-3),
    Param("approach_max_step_m", 10e-9, "largest z step of an approach", "m", 1e-11, 1e-6),
    Param(
        "approach_overshoot_fraction",
        0.2,
        "largest allowed force overshoot, as a fraction of the setpoint",
        "",
        0.01,
        1.0,
    ),
    Param(
        "approach_max_travel_m",
        3e-6,
        "z travel after which an approach without contact fails",
        "m",
        1e-9,
        1e-3,
    ),
    Param(
        "record_samples",
        200,
        "samples of each deflection reading (approach, ramp)",
        min=10,
        max=1_000_000,
    ),
    Param("ramp_max_force_n", 15e-9, "highest force of a sensitivity ramp", "N", 1e-12, 1e-5),
    Param("force_limit_n", 50e-9, "a ramp asking for more force is refused", "N", 1e-12, 1e-4),
    Param("ramp_points", 40, "points of a sensitivity ramp", min=8, max=10_000),
    Param(
        "ramp_start_above_m",
        40e-9,
        "a ramp starts this far off the contact point (its free part)",
        "m",
        1e-9,
        1e-5,
    ),
    Param("thermal_sample_rate_hz", 250e3, "rate of the thermal noise record", "Hz", 1e3, 1e8),
    Param("thermal_duration_s", 2.0, "length of the thermal noise record", "s", 0.01, 600.0),
    Param("thermal_block_samples", 50_000, "samples per published block", min=100, max=10**7),
    Param("temperature_k", ROOM_TEMPERATURE_K, "temperature of the cantilever", "K", 1.0, 1000.0),
    Param("temperature_stderr_k", 0.5, "standard error of that temperature", "K", 0.0, 100.0),
    Param("withdraw_distance_m", 2e-6, "z distance of a withdraw", "m", 1e-9, 1e-3),
    Param("rig_timeout_s", 20.0, "longest wait for one stage move or record", "s", 0.1, 600.0),
)

#: The sensitivities a thermal tune accepts (m/V): the deflection_sensor's range.
SENSITIVITY_RANGE_M_PER_V = (1e-12, 1e-3)
#: How long a goal waits for the stage's latched position (s).
POSITION_WAIT_S = 3.0
#: Goal states in which another node is using the rig for a session step.
_ACTIVE = (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING, GoalStatus.STATUS_CANCELING)


class ProbeError(NbvsError, RuntimeError):
    """A probe step failed; the message says which step and why (and what to do)."""


class ProbeCancelled(NbvsError, RuntimeError):
    """The goal was cancelled, or the node is shutting down."""


class ProbeController(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("probe_controller", **node_kwargs)
        self.p = declare(self, PARAMS)
        self.group = ReentrantCallbackGroup()
        self.move_srv = self.create_client(MoveStage, Topics.STAGE_MOVE, callback_group=self.group)
        self.acquire_srv = self.create_client(
            AcquireSignal, Topics.RIG_ACQUIRE, callback_group=self.group
        )
        self.sensor_params = self.create_client(
            GetParameters, "/deflection_sensor/get_parameters", callback_group=self.group
        )
        self.position: PointStamped | None = None
        self.create_subscription(
            PointStamped,
            Topics.STAGE_POSITION,
            lambda m: setattr(self, "position", m),
            LATCHED_QOS.profile(),
            callback_group=self.group,
        )
        self.active: dict[str, list[str]] = {}
        for action in (Topics.LEARN, Topics.EXECUTE):
            self.create_subscription(
                GoalStatusArray,
                f"{action}/_action/status",
                lambda m, a=action: self.on_status(a, m),
                ACTION_STATUS_QOS.profile(),
                callback_group=self.group,
            )
        self.pub_curve = self.create_publisher(
            ForceCurve, Topics.CAL_FORCE_CURVE, CALIBRATION_QOS.profile()
        )
        self.pub_thermal = self.create_publisher(
            SignalBlock, Topics.CAL_THERMAL, CALIBRATION_QOS.profile()
        )
        self.pub_result = self.create_publisher(
            CantileverCalibration, Topics.CAL_RESULT, CALIBRATION_QOS.profile()
        )
        self.lock = threading.Lock()  # one goal at a time: they share the stage and the rig
        # An accepted goal holds the rig from its acceptance on: its execute takes ``lock``
        # only later, and a second goal accepted in between would run right after it (a
        # second approach pressing on from the first's setpoint as if that were free).
        self.gate = threading.Lock()
        self.reserved = False
        self.stopping = threading.Event()
        # What the last approach found, per surface (the ramp starts from it).
        self.contact: dict[str, float] = {}
        self.in_contact = False
        # each server's execute callback is a guarded method (tests/nodes/test_guard.py)
        self.servers = [
            ActionServer(
                self, Approach, Topics.APPROACH, self.execute_approach, **self._options(True)
            ),
            ActionServer(
                self,
                CalibrateSensitivity,
                Topics.CALIBRATE_SENSITIVITY,
                self.execute_sensitivity,
                **self._options(True),
            ),
            ActionServer(
                self, ThermalTune, Topics.THERMAL_TUNE, self.execute_thermal, **self._options(True)
            ),
            ActionServer(
                self, Withdraw, Topics.WITHDRAW, self.execute_withdraw, **self._options(False)
            ),
        ]
        self.get_logger().info(
            "ready: /nbvs/approach, /nbvs/calibrate_sensitivity, /nbvs/thermal_tune, /nbvs/withdraw"
        )

    def _options(self, exclusive: bool) -> dict:
        """ActionServer keywords: the goal gate (an exclusive goal reserves the rig when it
        is accepted), cancel always accepted, our feedback QoS."""

        def on_goal(goal) -> GoalResponse:
            with self.gate:
                why = self.refusal(exclusive)
                if not why and exclusive:
                    self.reserved = True
            if why:
                self.get_logger().warning(f"refusing a {type(goal).__name__}: {why}")
                return GoalResponse.REJECT
            return GoalResponse.ACCEPT

        return {
            "goal_callback": on_goal,
            "cancel_callback": lambda _g: CancelResponse.ACCEPT,
            "callback_group": self.group,
            "result_timeout": RESULT_TIMEOUT_S,
            "feedback_pub_qos_profile": FEEDBACK_QOS.profile(),
        }

    # -- state -------------------------------------------------------------------------
    def on_status(self, action: str, msg: GoalStatusArray) -> None:
        self.active[action] = [
            bytes(s.goal_info.goal_id.uuid).hex()[:8]
            for s in msg.status_list
            if s.status in _ACTIVE
        ]

    def refusal(self, exclusive: bool) -> str:
        """Why a goal must be refused now ("" = accept)."""
        if self.stopping.is_set():
            return "probe_controller is shutting down"
        if not exclusive:
            return ""
        # a server that died mid-goal leaves its latched "executing" status: not busy
        busy = [
            a.rsplit("/", 1)[-1]
            for a, ids in self.active.items()
            if ids and self.count_publishers(f"{a}/_action/status") > 0
        ]
        if busy:
            return (
                f"a session step is using the rig ({', '.join(busy)} in progress); wait for "
                "it to finish or cancel it"
            )
        if self.lock.locked() or self.reserved:
            return "another probe goal is in progress; wait for it or cancel it"
        return ""

    def before_shutdown(self) -> None:
        self.stopping.set()
        if self.lock.acquire(timeout=10.0):
            self.lock.release()

    # -- rig access (blocking, from action threads) --------------------------------------
    def _check(self, handle) -> None:
        if self.stopping.is_set():
            raise ProbeCancelled("probe_controller is shutting down")
        if handle is not None and handle.is_cancel_requested:
            raise ProbeCancelled("cancelled")

    def _call(self, client, request, what: str, timeout_s: float, handle=None):
        if not client.wait_for_service(timeout_sec=min(5.0, timeout_s)):
            raise ProbeError(f"{what}: the service {client.srv_name} is not available")
        return wait_future(
            client.call_async(request),
            timeout_s,
            f"{what} did not answer within {timeout_s:g} s",
            error=ProbeError,
            check=lambda: self._check(handle),
        )

    def calibration(self) -> tuple[float, float, float, float]:
        """K_t (N/m), C_t (m/V) and their stderrs as the deflection_sensor holds them now."""
        names = [
            "spring_constant_n_per_m",
            "sensitivity_m_per_v",
            "spring_constant_stderr_n_per_m",
            "sensitivity_stderr_m_per_v",
        ]
        resp = self._call(
            self.sensor_params,
            GetParameters.Request(names=names),
            "deflection_sensor get_parameters",
            5.0,
        )
        vals = [parameter_value_to_python(v) for v in resp.values]
        if len(vals) != 4 or not all(isinstance(v, float) for v in vals):
            raise ProbeError(f"deflection_sensor answered {vals!r} for {names}")
        return vals[0], vals[1], vals[2], vals[3]

    def stage_z(self) -> float:
        try:  # latched: normally there at once, but a goal can beat a new subscription
            pos = wait_until(lambda: self.position, POSITION_WAIT_S, "", poll_s=0.02)
        except TimeoutError:
            raise ProbeError(
                f"no stage position on {Topics.STAGE_POSITION} within {POSITION_WAIT_S:g} s: "
                "is xy_stage running?"
            ) from None
        return float(pos.point.z)

    def on_surface(self, surface: str, handle) -> str:
        """Wait until the stage's latched position says ``surface`` ("" = any); its name."""
        self.stage_z()

        def there() -> bool:
            pos = self.position
            return pos is not None and (not surface or pos.header.frame_id == surface)

        try:
            wait_until(there, POSITION_WAIT_S, "", poll_s=0.02, check=lambda: self._check(handle))
        except TimeoutError:
            raise ProbeError(
                f"the stage is at {self.surface() or 'an unnamed position'}, not on the "
                f"{surface} surface: select_surface {surface} first"
            ) from None
        return self.surface()

    def surface(self) -> str:
        pos = self.position
        return pos.header.frame_id if pos is not None else ""

    def move_z(self, z_m: float, speed_m_per_s: float, handle=None) -> float:
        req = MoveStage.Request(axes="z", z_m=float(z_m), max_speed_m_per_s=float(speed_m_per_s))
        pos = self.position
        if pos is not None:
            req.x_m, req.y_m = float(pos.point.x), float(pos.point.y)
        timeout = self.p["rig_timeout_s"] + abs(z_m - self.stage_z()) / speed_m_per_s
        resp = self._call(self.move_srv, req, "xy_stage move", timeout, handle)
        if not resp.success:
            raise ProbeError(f"xy_stage refused the z move to {z_m:.6g} m: {resp.message}")
        return float(resp.z_m)

    def acquire(self, run_id: str, rate_Hz: float, n: int, handle=None) -> np.ndarray:
        req = AcquireSignal.Request(run_id=run_id, sample_rate_hz=float(rate_Hz), n_samples=n)
        resp = self._call(
            self.acquire_srv, req, "rig acquire", self.p["rig_timeout_s"] + n / rate_Hz, handle
        )
        if not resp.success:
            raise ProbeError(f"the rig refused a photodiode record: {resp.message}")
        v = np.asarray(resp.record.data, dtype=float)
        if v.size != n or not np.isfinite(v).all():
            raise ProbeError(
                f"the rig's photodiode record {run_id} has {v.size} samples (asked {n}) or "
                "non-finite values"
            )
        return v

    def reading(self, tag: str, handle) -> tuple[float, float]:
        """Mean photodiode volts of a short record and its standard error (V)."""
        n = self.p["record_samples"]
        v = self.acquire(tag, self.p["sample_rate_hz"], n, handle)
        return float(v.mean()), float(v.std(ddof=1) / math.sqrt(n))

    # -- approach ------------------------------------------------------------------------
    @guarded_action("approach", Approach.Result)
    def execute_approach(self, handle):
        return self._exclusive(handle, Approach.Result(), self._approach)

    def _exclusive(self, handle, result, body):
        """:meth:`_finish` under the lock; the goal's reservation ends with it."""
        try:
            with self.lock:
                return self._finish(handle, result, body)
        finally:
            self.reserved = False

    def _finish(self, handle, result, body):
        """Run ``body(handle, result)``; a ProbeError/cancel becomes the goal's outcome."""
        try:
            body(handle, result)
        except ProbeCancelled as exc:
            result.success, result.message = False, str(exc)
            self.get_logger().warning(result.message)
            if handle.is_cancel_requested:
                handle.canceled()
            else:
                handle.abort()
            return result
        except (ProbeError, ValueError) as exc:
            result.success, result.message = False, str(exc)
            self.get_logger().error(result.message)
            handle.abort()
            return result
        result.success = True
        self.get_logger().info(result.message)
        handle.succeed()
        return result

    def _session(self, goal) -> str:
        session = goal.session_id or "probe"
        check_session_id(session, "session_id")
        return session

    def _approach(self, handle, result) -> None:
        goal = handle.request
        session = self._session(goal)
        setpoint = goal.setpoint_n or self.p["approach_setpoint_n"]
        speed = min(goal.max_speed_m_per_s or math.inf, self.p["approach_speed_m_per_s"])
        travel = goal.max_travel_m or self.p["approach_max_travel_m"]
        for name, v in (("setpoint_n", setpoint), ("max_speed_m_per_s", speed)):
            if not (math.isfinite(v) and v > 0):
                raise ProbeError(f"approach {name} = {v!r} must be finite and > 0")
        if setpoint > self.p["force_limit_n"]:  # it would press the tip that hard
            raise ProbeError(
                f"approach setpoint_n = {setpoint:.3g} N exceeds the force limit "
                f"force_limit_n = {self.p['force_limit_n']:.3g} N; ask for at most that"
            )
        if not (math.isfinite(travel) and 0 < travel <= 1e-3):
            raise ProbeError(f"approach max_travel_m = {travel!r} must lie in (0, 1e-3] m")
        if goal.surface and goal.surface not in ("soft", "hard"):
            raise ProbeError(f"approach surface {goal.surface!r} must be 'soft', 'hard' or ''")
        surface = self.on_surface(goal.surface, handle)
        if self.in_contact:
            # the force is measured from the first reading: started in contact, the approach
            # would press on by another setpoint
            raise ProbeError(
                "the tip is in contact (a previous approach): withdraw before approaching again"
            )
        K, C, _, _ = self.calibration()
        z0 = z = self.stage_z()
        free_V, sem_V = self.reading(f"{session}-approach-0", handle)
        noise_N = K * C * sem_V * math.sqrt(2.0)
        threshold = contact_threshold_N(noise_N, setpoint)
        zs, forces = [z], [0.0]
        force, steps, contact = 0.0, 0, False
        k_c: float | None = None  # measured contact stiffness dF/dz of the last step
        while True:
            self._check(handle)
            step = next_approach_step_m(
                force,
                setpoint,
                K,
                contact,
                self.p["approach_max_step_m"],
                self.p["approach_overshoot_fraction"],
                contact_stiffness_N_per_m=k_c,
            )
            if z + step - z0 > travel:
                self.move_z(z0, speed, handle)
                raise ProbeError(
                    f"approach found no surface within {travel:.3g} m of z travel (stage z "
                    f"{z0:.4g} -> {z:.4g} m, force {force:.3g} N, contact threshold "
                    f"{threshold:.3g} N); the stage went back to z = {z0:.4g} m: check the "
                    "sample is under the tip, or raise approach_max_travel_m"
                )
            z = self.move_z(z + step, speed, handle)
            steps += 1
            mean_V, _ = self.reading(f"{session}-approach-{steps}", handle)
            force = K * C * (mean_V - free_V)
            zs.append(z)
            forces.append(force)
            if contact and forces[-2] > threshold:
                k_c = (forces[-1] - forces[-2]) / (zs[-1] - zs[-2])
            contact = contact or force > threshold
            # the tip touches from here on, even if the goal ends (cancelled) before the
            # setpoint: a thermal tune must then be refused until a withdraw
            self.in_contact = self.in_contact or contact
            handle.publish_feedback(
                Approach.Feedback(
                    z_m=z, force_n=force, fraction_of_travel=(z - z0) / travel, in_contact=contact
                )
            )
            if force >= setpoint:
                break
        # the contact point from the first part of the loading only (a Hertz contact's
        # force curve bends up: a line through all of it meets zero too late)
        za, fa = np.array(zs), np.array(forces)
        early = fa <= max(0.3 * setpoint, 2 * threshold)
        zc = contact_point_z_m(za[early], fa[early], threshold)
        self.contact[surface] = zc
        self.in_contact = True
        result.contact_z_m, result.final_z_m, result.final_force_n = zc, z, force
        result.overshoot_fraction = (force - setpoint) / setpoint
        result.steps = steps
        where = f"on the {surface} surface" if surface else "at the stage position"
        result.message = (
            f"{where}: contact at z = {zc:.5g} m, "
            f"stopped at z = {z:.5g} m with {force:.3g} N (setpoint {setpoint:.3g} N, "
            f"overshoot {100 * result.overshoot_fraction:+.1f} %) after {steps} steps"
        )

    # -- sensitivity ---------------------------------------------------------------------
    @guarded_action("calibrate_sensitivity", CalibrateSensitivity.Result)
    def execute_sensitivity(self, handle):
        return self._exclusive(handle, CalibrateSensitivity.Result(), self._sensitivity)

    def _sensitivity(self, handle, result) -> None:
        goal = handle.request
        session = self._session(goal)
        max_force = goal.max_force_n or self.p["ramp_max_force_n"]
        limit = self.p["force_limit_n"]
        if not (math.isfinite(max_force) and max_force > 0):
            raise ProbeError(f"calibrate_sensitivity max_force_n = {max_force!r} must be > 0")
        if max_force > limit:
            raise ProbeError(
                f"a ramp to {max_force:.3g} N would exceed the force limit force_limit_n = "
                f"{limit:.3g} N; ask for at most {limit:.3g} N"
            )
        points = goal.points or self.p["ramp_points"]
        if not 8 <= points <= 10_000:
            raise ProbeError(f"calibrate_sensitivity points = {points} must lie in [8, 10000]")
        try:
            surface = self.on_surface("hard", handle)
        except ProbeError:
            surface = self.surface()
        if surface != "hard":
            raise ProbeError(
                f"the tip is over the {surface or 'unknown'} surface: a sensitivity ramp "
                "needs the hard reference (select_surface hard, approach, then calibrate)"
            )
        zc = self.contact.get(surface)
        if zc is None:
            raise ProbeError(
                "no contact point known on the hard reference: run /nbvs/approach on it first"
            )
        K, C, _, _ = self.calibration()
        start = zc - self.p["ramp_start_above_m"]
        # nominal travel to max_force, with 50 % margin for a lever softer than believed
        # (the ramp stops as soon as the measured force reaches max_force)
        end = zc + 1.5 * max_force / K
        zs_plan = np.linspace(start, end, points)
        speed = self.p["approach_speed_m_per_s"]
        self.move_z(start, speed, handle)
        self.in_contact = True  # the ramp presses on the surface until it is back at start
        n = self.p["record_samples"]
        rate = self.p["sample_rate_hz"]
        zs: list[float] = []
        means: list[float] = []
        sems: list[float] = []
        free_V = None
        for i, zt in enumerate(zs_plan):
            self._check(handle)
            z = self.move_z(float(zt), speed, handle)
            mean_V, sem_V = self.reading(f"{session}-ramp-{i}", handle)
            free_V = mean_V if free_V is None else free_V
            zs.append(z)
            means.append(mean_V)
            sems.append(sem_V)
            handle.publish_feedback(
                CalibrateSensitivity.Feedback(
                    point=i + 1, points=points, z_m=z, photodiode_v=mean_V
                )
            )
            if K * C * (mean_V - free_V) >= max_force:
                break
        self.move_z(start, speed, handle)
        self.in_contact = False
        curve = ForceCurve(
            session_id=session,
            curve_id=f"{session}-sensitivity",
            surface=surface,
            z_m=zs,
            photodiode_v=means,
            photodiode_sem_v=sems,
            samples_per_point=n,
            sample_rate_hz=rate,
        )
        curve.header.stamp = self.get_clock().now().to_msg()
        try:
            fit = fit_force_curve(np.array(zs), np.array(means), np.array(sems))
        except SensitivityFitError as exc:
            self.pub_curve.publish(curve)
            raise ProbeError(f"sensitivity fit of the force curve failed: {exc}") from None
        curve.fitted = [bool(b) for b in fit.fitted]
        curve.contact_z_m = fit.contact_z_m
        curve.slope_v_per_m = fit.slope_V_per_m
        self.pub_curve.publish(curve)
        result.sensitivity_m_per_v = fit.sensitivity_m_per_V
        result.sensitivity_stderr_m_per_v = fit.sensitivity_stderr_m_per_V
        result.r_squared = fit.r_squared
        result.residual_rms_v = fit.residual_rms_V
        result.contact_z_m = fit.contact_z_m
        result.curve = curve
        result.message = (
            f"sensitivity C_t = {fit.sensitivity_m_per_V * 1e9:.4f} +- "
            f"{fit.sensitivity_stderr_m_per_V * 1e9:.4f} nm/V from {int(fit.fitted.sum())} of "
            f"{len(zs)} points (R^2 {fit.r_squared:.6f}; the sensor held {C * 1e9:.4g} nm/V)"
        )

    # -- thermal tune --------------------------------------------------------------------
    @guarded_action("thermal_tune", ThermalTune.Result)
    def execute_thermal(self, handle):
        return self._exclusive(handle, ThermalTune.Result(), self._thermal)

    def _thermal(self, handle, result) -> None:
        goal = handle.request
        session = self._session(goal)
        if self.in_contact:
            raise ProbeError(
                "the tip is in contact (after an approach): withdraw before a thermal tune"
            )
        T = goal.temperature_k or self.p["temperature_k"]
        if not (math.isfinite(T) and 1.0 <= T <= 1000.0):
            raise ProbeError(f"thermal_tune temperature_k = {T!r} must lie in [1, 1000] K")
        K_nom, C, _, sC = self.calibration()
        if goal.sensitivity_m_per_v:
            C, sC = goal.sensitivity_m_per_v, goal.sensitivity_stderr_m_per_v
        if not (math.isfinite(C) and C > 0 and math.isfinite(sC) and sC >= 0):
            raise ProbeError(
                f"thermal_tune sensitivity {C!r} m/V (stderr {sC!r}) must be > 0 (stderr >= 0)"
            )
        if not SENSITIVITY_RANGE_M_PER_V[0] <= C <= SENSITIVITY_RANGE_M_PER_V[1]:
            lo, hi = SENSITIVITY_RANGE_M_PER_V
            raise ProbeError(
                f"thermal_tune sensitivity {C!r} m/V is outside [{lo:g}, {hi:g}] m/V (the "
                "deflection_sensor's range); give the C_t of a force curve in m/V"
            )
        rate = self.p["thermal_sample_rate_hz"]
        n = int(round(self.p["thermal_duration_s"] * rate))
        run_id = f"{session}-thermal"
        handle.publish_feedback(ThermalTune.Feedback(stage="recording", fraction_done=0.0))
        v = self.acquire(run_id, rate, n, handle)
        self.publish_record(run_id, v, rate)
        handle.publish_feedback(ThermalTune.Feedback(stage="fitting", fraction_done=0.5))
        f, psd, n_avg = thermal_psd(v, rate)
        try:
            fit = fit_sho(f, psd, n_avg)
        except ThermalFitError as exc:
            raise ProbeError(f"thermal tune fit failed: {exc}") from None
        k = spring_constant(fit, C, sC, T, self.p["temperature_stderr_k"])
        cal = CantileverCalibration(
            session_id=session,
            method="thermal_sho",
            sensitivity_m_per_v=float(C),
            sensitivity_stderr_m_per_v=float(sC),
            spring_constant_n_per_m=k.spring_constant_N_per_m,
            spring_constant_stderr_n_per_m=k.stderr_N_per_m,
            f0_hz=fit.resonance_Hz,
            f0_stderr_hz=fit.resonance_stderr_Hz,
            q=fit.quality_factor,
            q_stderr=fit.quality_factor_stderr,
            temperature_k=float(T),
            optical_lever_factor=k.optical_lever_factor,
            fit_reduced_chi2=fit.reduced_chi2,
            thermal_record_id=run_id,
        )
        cal.header.stamp = self.get_clock().now().to_msg()
        cal.details_json = json.dumps(
            {
                "band_Hz": list(fit.band_Hz),
                "n_bins": fit.n_bins,
                "floor_V2_per_Hz": fit.floor_V2_per_Hz,
                "amplitude_V2_per_Hz": fit.amplitude_V2_per_Hz,
                "mean_square_V2": fit.mean_square_V2,
                "mean_square_stderr_V2": fit.mean_square_stderr_V2,
                "n_averages": float(n_avg),
                "sample_rate_Hz": rate,
                "n_samples": n,
                "relative_stderr_fit": k.relative_stderr_fit,
                "relative_stderr_sensitivity": k.relative_stderr_sensitivity,
                "relative_stderr_temperature": k.relative_stderr_temperature,
                "temperature_stderr_K": self.p["temperature_stderr_k"],
                "spring_constant_nominal_N_per_m": K_nom,
            }
        )
        self.pub_result.publish(cal)
        result.calibration = cal
        result.message = (
            f"K_t = {k.spring_constant_N_per_m:.5g} +- {k.stderr_N_per_m:.2g} N/m "
            f"(f0 {fit.resonance_Hz / 1e3:.4g} kHz, Q {fit.quality_factor:.3g}, reduced chi2 "
            f"{fit.reduced_chi2:.2f}; the sensor held {K_nom:.4g} N/m)"
        )

    def publish_record(self, run_id: str, v: np.ndarray, rate: float) -> None:
        """The thermal record as SignalBlocks (one run, block by block, like a run)."""
        bs = self.p["thermal_block_samples"]
        stamp = self.get_clock().now().to_msg()
        for i, a in enumerate(range(0, v.size, bs)):
            blk = SignalBlock(
                run_id=run_id,
                signal="photodiode",
                unit="V",
                surface="free",
                first_sample_index=a,
                record_start_index=0,
                record_length=v.size,
                sample_rate_hz=float(rate),
                block_index=i,
                last=a + bs >= v.size,
                data=v[a : a + bs].tolist(),
            )
            blk.header.stamp = stamp
            self.pub_thermal.publish(blk)

    # -- withdraw ------------------------------------------------------------------------
    @guarded_action("withdraw", Withdraw.Result)
    def execute_withdraw(self, handle):
        # A goal in progress was cancelled by whoever asks for the withdraw; give it time.
        deadline = time.monotonic() + 15.0
        while not self.lock.acquire(timeout=0.1):
            if time.monotonic() > deadline or handle.is_cancel_requested:
                res = Withdraw.Result(success=False, message="another probe goal did not end")
                handle.abort()
                return res
        try:
            return self._finish(handle, Withdraw.Result(), self._withdraw)
        finally:
            self.lock.release()

    def _withdraw(self, handle, result) -> None:
        # The session id is not checked: lifting the tip is always safe, and it is only a
        # label here (never a path).
        goal = handle.request
        d = goal.distance_m or self.p["withdraw_distance_m"]
        if not (math.isfinite(d) and 0 < d <= 1e-3):
            raise ProbeError(f"withdraw distance_m = {d!r} must lie in (0, 1e-3] m")
        z0 = self.stage_z()
        # The stage refuses moves while a run plays: a failing session's run is being
        # cancelled - or, when its learner died, plays to its end (up to a record, ~7 s):
        # retry until it is over (rig_timeout_s).
        deadline = time.monotonic() + self.p["rig_timeout_s"]
        while True:
            try:
                z = self.move_z(z0 - d, self.p["approach_speed_m_per_s"] * 10.0, handle)
                break
            except ProbeError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.in_contact = False
        handle.publish_feedback(Withdraw.Feedback(z_m=z))
        result.z_m = z
        result.message = f"withdrawn: stage z from {z0:.5g} to {z:.5g} m"


def main() -> int:
    return run_node(ProbeController)


if __name__ == "__main__":
    raise SystemExit(main())
