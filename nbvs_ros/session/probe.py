"""The session's probe steps: approach, sensitivity, thermal tune, withdraw, calibration.

:class:`ProbeClient` calls probe_controller's actions and the stage's ``/nbvs/stage/move``
with the session's liveness checks; :meth:`ProbeClient.calibrate` is the sequence of
``nbvs calibrate`` and of ``--calibrate``: select the hard reference -> approach ->
force-curve sensitivity -> withdraw -> thermal tune (its K_t uses the fresh C_t).
:meth:`ProbeClient.apply` writes the result into the deflection_sensor's (and the
compliance_estimator's) parameters, so the runs that follow use it and the bag records it.
"""

from __future__ import annotations

import json
from typing import Any

from nbvs_msgs.action import Approach, CalibrateSensitivity, ThermalTune, Withdraw
from nbvs_msgs.srv import MoveStage
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from ..graph import Topics
from ..nodes.actions import SafeActionClient as ActionClient
from .options import SessionError

#: Longest approach, ramp or thermal tune (s); a dead node is noticed at once anyway.
PROBE_STEP_TIMEOUT_S = 600.0
#: A session that lifts the tip to change the surface lowers it back by the same distance.
LIFT_M = 2e-6


def calibration_block(sens, cal, approach: dict | None = None) -> dict:
    """The session JSON's ``calibration`` block (SI names) from the two actions' results."""
    try:
        details = json.loads(cal.details_json or "{}")
    except ValueError:
        details = {}
    return {
        "method": "force_curve+thermal_sho",
        "spring_constant_N_per_m": cal.spring_constant_n_per_m,
        "spring_constant_N_per_m_stderr": cal.spring_constant_stderr_n_per_m,
        "sensitivity_m_per_V": sens.sensitivity_m_per_v,
        "sensitivity_m_per_V_stderr": sens.sensitivity_stderr_m_per_v,
        "sensitivity_r_squared": sens.r_squared,
        "sensitivity_points": int(sum(bool(b) for b in sens.curve.fitted)),
        "f0_Hz": cal.f0_hz,
        "f0_Hz_stderr": cal.f0_stderr_hz,
        "Q": cal.q,
        "Q_stderr": cal.q_stderr,
        "temperature_K": cal.temperature_k,
        "optical_lever_factor": cal.optical_lever_factor,
        "thermal_fit_reduced_chi2": cal.fit_reduced_chi2,
        "contact_z_m": sens.contact_z_m,
        "force_curve_id": sens.curve.curve_id,
        "thermal_record_id": cal.thermal_record_id,
        "nominal": {
            "spring_constant_N_per_m": details.get("spring_constant_nominal_N_per_m"),
        },
        "thermal_fit": details,
        **({"approach": approach} if approach else {}),
    }


def approach_record(res) -> dict:
    return {
        "contact_z_m": res.contact_z_m,
        "final_z_m": res.final_z_m,
        "final_force_N": res.final_force_n,
        "overshoot_fraction": res.overshoot_fraction,
        "steps": int(res.steps),
    }


class ProbeClient:
    """probe_controller's actions and the stage's z moves, from a session client."""

    def __init__(self, graph) -> None:
        self.graph = graph  # a SessionClient (wait, failure, say, node, select)
        node = graph.node
        self.approach_client = ActionClient(node, Approach, Topics.APPROACH)
        self.sens_client = ActionClient(node, CalibrateSensitivity, Topics.CALIBRATE_SENSITIVITY)
        self.thermal_client = ActionClient(node, ThermalTune, Topics.THERMAL_TUNE)
        self.withdraw_client = ActionClient(node, Withdraw, Topics.WITHDRAW)
        self.move_srv = node.create_client(MoveStage, Topics.STAGE_MOVE)
        self.in_contact = False

    def pending(self) -> dict:
        """What wait_ready waits for when the session uses the probe."""
        return {
            "probe_controller (/nbvs/approach)": self.approach_client.server_is_ready,
            "probe_controller (/nbvs/withdraw)": self.withdraw_client.server_is_ready,
            "probe_controller (/nbvs/thermal_tune)": self.thermal_client.server_is_ready,
            "probe_controller (/nbvs/calibrate_sensitivity)": self.sens_client.server_is_ready,
            "xy_stage (/nbvs/stage/move)": self.move_srv.service_is_ready,
        }

    def _goal(self, client, goal, step: str):
        return self.graph._action(client, goal, PROBE_STEP_TIMEOUT_S, "probe_controller", step)

    # -- steps -----------------------------------------------------------------------------
    def approach(self, session_id: str, setpoint_N: float = 0.0, surface: str = "") -> dict:
        goal = Approach.Goal(session_id=session_id, surface=surface, setpoint_n=float(setpoint_N))
        res = self._goal(self.approach_client, goal, "approach")
        self.in_contact = True
        return approach_record(res)

    def sensitivity(self, session_id: str):
        return self._goal(
            self.sens_client, CalibrateSensitivity.Goal(session_id=session_id), "sensitivity"
        )

    def thermal(self, session_id: str, sensitivity_m_per_V: float, stderr_m_per_V: float):
        goal = ThermalTune.Goal(
            session_id=session_id,
            sensitivity_m_per_v=float(sensitivity_m_per_V),
            sensitivity_stderr_m_per_v=float(stderr_m_per_V),
        )
        return self._goal(self.thermal_client, goal, "thermal tune")

    def withdraw(self, session_id: str, distance_m: float = 0.0, step: str = "withdraw") -> float:
        res = self._goal(
            self.withdraw_client,
            Withdraw.Goal(session_id=session_id, distance_m=float(distance_m)),
            step,
        )
        self.in_contact = False
        return float(res.z_m)

    def move_z(self, z_m: float) -> float:
        req = MoveStage.Request(axes="z", z_m=float(z_m), max_speed_m_per_s=1e-3)
        resp = self.graph.wait(self.move_srv.call_async(req), 60.0, "xy_stage stage/move")
        if not resp.success:
            raise self.graph.failure(f"xy_stage z move: {resp.message}")
        return float(resp.z_m)

    def calibrate(self, session_id: str) -> dict:
        """hard reference -> approach -> sensitivity -> withdraw -> thermal tune."""
        self.graph.select("hard")
        approach = self.approach(session_id, surface="hard")
        sens = self.sensitivity(session_id)
        self.withdraw(session_id)
        res = self.thermal(session_id, sens.sensitivity_m_per_v, sens.sensitivity_stderr_m_per_v)
        return calibration_block(sens, res.calibration, approach)

    def change_surface(self, session_id: str, surface: str) -> None:
        """Lift the tip, move to ``surface``, lower it back to the same stage z.

        The method replays the learned input on the hard reference at the same piezo
        history and the same base position as on the sample, so the stage returns exactly
        to the z it had (a closed-loop z axis); the tip never drags across the holder.
        """
        if not self.in_contact:
            self.graph.select(surface)
            return
        z = self.withdraw(session_id, LIFT_M, f"lift for the {surface} surface")
        self.graph.select(surface)
        self.move_z(z + LIFT_M)
        self.in_contact = True

    def apply(self, block: dict) -> None:
        """Set the calibration on deflection_sensor and compliance_estimator (between runs)."""
        values = {
            "spring_constant_n_per_m": block["spring_constant_N_per_m"],
            "sensitivity_m_per_v": block["sensitivity_m_per_V"],
            "spring_constant_stderr_n_per_m": block["spring_constant_N_per_m_stderr"],
            "sensitivity_stderr_m_per_v": block["sensitivity_m_per_V_stderr"],
        }
        for node in ("deflection_sensor", "compliance_estimator"):
            set_parameters(self.graph, node, values)
        self.graph.say(
            "calibration applied: K_t = {:.5g} N/m, C_t = {:.5g} nm/V".format(
                values["spring_constant_n_per_m"], values["sensitivity_m_per_v"] * 1e9
            )
        )


def set_parameters(graph, node: str, values: dict[str, Any]) -> None:
    """Set float parameters on ``node``; SessionError naming the refused one."""
    client = graph.node.create_client(SetParameters, f"/{node}/set_parameters")
    try:
        params = [
            Parameter(
                name=k,
                value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v)),
            )
            for k, v in values.items()
        ]
        resp = graph.call(client, SetParameters.Request(parameters=params), f"{node} set")
        for name, r in zip(values, resp.results, strict=True):
            if not r.successful:
                raise SessionError(f"{node} refused {name} = {values[name]!r}: {r.reason}")
    finally:
        graph.node.destroy_client(client)
