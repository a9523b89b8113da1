"""The rig as probe_controller's procedures see it: blocking callables over DDS, and messages.

:class:`ProbeRigLink` gives the core procedures their callables: the stage z move
(``/nbvs/stage/move``), photodiode records (``/nbvs/rig/acquire``), one short reading (mean
and standard error), the stage's latched position and surface, and the deflection_sensor's
calibration (its parameters).  Each call waits at most ``rig_timeout_s`` (plus the move's
travel or the record's duration) and polls ``check`` so that a cancel or a shutdown ends it.
The message builders turn the procedures' results into the published ForceCurve,
CantileverCalibration and SignalBlocks.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from nbvs_msgs.msg import CantileverCalibration, ForceCurve, SignalBlock
from nbvs_msgs.srv import AcquireSignal, MoveStage
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from ..core.control.probe import ProbeError, ProbeRig, mean_and_sem
from ..core.control.ramp import RampResult
from ..core.control.thermal_tune import ThermalTuneResult
from ..graph import LATCHED_QOS, Topics
from ..waiting import wait_future, wait_until

#: How long a goal waits for the stage's latched position (s).
POSITION_WAIT_S = 3.0
#: Longest wait for a service to be there (s).
SERVICE_WAIT_S = 5.0
#: The deflection_sensor's calibration parameters, in the order :meth:`calibration` returns.
CALIBRATION_NAMES = (
    "spring_constant_n_per_m",
    "sensitivity_m_per_v",
    "spring_constant_stderr_n_per_m",
    "sensitivity_stderr_m_per_v",
)


class ProbeRigLink:
    """The stage, the rig and the deflection sensor as blocking calls from action threads.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose clients and subscription these are.
    group : rclpy.callback_groups.CallbackGroup
        Their callback group (reentrant: the calls block in action threads).
    settings : callable
        Returns the :class:`~nbvs_ros.core.control.probe.ProbeRig` settings now.
    check : callable
        Polled while waiting; raises to end the wait (a cancel, a shutdown).
    """

    def __init__(
        self,
        node: Node,
        group: Any,
        settings: Callable[[], ProbeRig],
        check: Callable[[], None],
    ) -> None:
        self.node, self.settings, self.check = node, settings, check
        self.move_srv = node.create_client(MoveStage, Topics.STAGE_MOVE, callback_group=group)
        self.acquire_srv = node.create_client(
            AcquireSignal, Topics.RIG_ACQUIRE, callback_group=group
        )
        self.sensor_params = node.create_client(
            GetParameters, "/deflection_sensor/get_parameters", callback_group=group
        )
        self.position: PointStamped | None = None
        node.create_subscription(
            PointStamped,
            Topics.STAGE_POSITION,
            lambda m: setattr(self, "position", m),
            LATCHED_QOS.profile(),
            callback_group=group,
        )

    def _call(self, client, request, what: str, timeout_s: float):
        if not client.wait_for_service(timeout_sec=min(SERVICE_WAIT_S, timeout_s)):
            raise ProbeError(f"{what}: the service {client.srv_name} is not available")
        return wait_future(
            client.call_async(request),
            timeout_s,
            f"{what} did not answer within {timeout_s:g} s",
            error=ProbeError,
            check=self.check,
        )

    # -- the deflection sensor's calibration ---------------------------------------------
    def calibration(self) -> tuple[float, float, float, float]:
        """K_t (N/m), C_t (m/V) and their stderrs as the deflection_sensor holds them now."""
        names = list(CALIBRATION_NAMES)
        resp = self._call(
            self.sensor_params,
            GetParameters.Request(names=names),
            "deflection_sensor get_parameters",
            SERVICE_WAIT_S,
        )
        vals = [parameter_value_to_python(v) for v in resp.values]
        if len(vals) != 4 or not all(isinstance(v, float) for v in vals):
            raise ProbeError(f"deflection_sensor answered {vals!r} for {names}")
        return vals[0], vals[1], vals[2], vals[3]

    # -- the stage -----------------------------------------------------------------------
    def stage_z(self) -> float:
        """The stage z (m) from its latched position."""
        try:  # latched: normally there at once, but a goal can beat a new subscription
            pos: PointStamped = wait_until(lambda: self.position, POSITION_WAIT_S, "", poll_s=0.02)
        except TimeoutError:
            raise ProbeError(
                f"no stage position on {Topics.STAGE_POSITION} within {POSITION_WAIT_S:g} s: "
                "is xy_stage running?"
            ) from None
        return float(pos.point.z)

    def surface(self) -> str:
        """The surface the stage last said is under the tip ("" = none)."""
        pos = self.position
        return pos.header.frame_id if pos is not None else ""

    def on_surface(self, surface: str, required: bool = True) -> str:
        """Wait until the stage's position says ``surface`` ("" = any); the surface now.

        ``required=False``: the surface now after the wait, whether or not it is ``surface``
        (the caller refuses with its own words).
        """

        def there() -> bool:
            pos = self.position
            return pos is not None and (not surface or pos.header.frame_id == surface)

        try:
            self.stage_z()
            wait_until(there, POSITION_WAIT_S, "", poll_s=0.02, check=self.check)
        except (ProbeError, TimeoutError) as exc:
            if not required:
                return self.surface()
            if isinstance(exc, ProbeError):
                raise
            raise ProbeError(
                f"the stage is at {self.surface() or 'an unnamed position'}, not on the "
                f"{surface} surface: select_surface {surface} first"
            ) from None
        return self.surface()

    def move_z(self, z_m: float, speed_m_per_s: float) -> float:
        """Move the stage z to ``z_m`` (m) at most at ``speed_m_per_s`` (m/s); the z reached."""
        req = MoveStage.Request(axes="z", z_m=float(z_m), max_speed_m_per_s=float(speed_m_per_s))
        pos = self.position
        if pos is not None:
            req.x_m, req.y_m = float(pos.point.x), float(pos.point.y)
        timeout = self.settings().timeout_s + abs(z_m - self.stage_z()) / speed_m_per_s
        resp = self._call(self.move_srv, req, "xy_stage move", timeout)
        if not resp.success:
            raise ProbeError(f"xy_stage refused the z move to {z_m:.6g} m: {resp.message}")
        return float(resp.z_m)

    def move_z_between_runs(self, z_m: float, speed_m_per_s: float) -> float:
        """:meth:`move_z`, retried for ``rig_timeout_s`` while the stage refuses it.

        The stage refuses moves while a run plays: a failing session's run is being
        cancelled - or, when its learner died, plays to its end (up to a record, ~7 s).
        """
        deadline = time.monotonic() + self.settings().timeout_s
        while True:
            try:
                return self.move_z(z_m, speed_m_per_s)
            except ProbeError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    # -- the rig's records ---------------------------------------------------------------
    def acquire(self, run_id: str, rate_Hz: float, n: int) -> np.ndarray:
        """A photodiode record ``run_id`` of ``n`` samples at ``rate_Hz`` (V)."""
        req = AcquireSignal.Request(run_id=run_id, sample_rate_hz=float(rate_Hz), n_samples=n)
        timeout = self.settings().timeout_s + n / rate_Hz
        resp = self._call(self.acquire_srv, req, "rig acquire", timeout)
        if not resp.success:
            raise ProbeError(f"the rig refused a photodiode record: {resp.message}")
        v = np.asarray(resp.record.data, dtype=float)
        if v.size != n or not np.isfinite(v).all():
            raise ProbeError(
                f"the rig's photodiode record {run_id} has {v.size} samples (asked {n}) or "
                "non-finite values"
            )
        return v

    def reading(self, run_id: str) -> tuple[float, float]:
        """Mean photodiode volts of a short record and its standard error (V)."""
        s = self.settings()
        return mean_and_sem(self.acquire(run_id, s.sample_rate_Hz, s.record_samples))


# -- messages ------------------------------------------------------------------------------
def force_curve_msg(
    node: Node, session: str, surface: str, ramp: RampResult, rig: ProbeRig
) -> ForceCurve:
    """The ramp as a ForceCurve (with its fit, when there is one)."""
    curve = ForceCurve(
        session_id=session,
        curve_id=f"{session}-sensitivity",
        surface=surface,
        z_m=ramp.z_m.tolist(),
        photodiode_v=ramp.photodiode_V.tolist(),
        photodiode_sem_v=ramp.sem_V.tolist(),
        samples_per_point=rig.record_samples,
        sample_rate_hz=rig.sample_rate_Hz,
    )
    curve.header.stamp = node.get_clock().now().to_msg()
    if ramp.fit is not None:
        curve.fitted = [bool(b) for b in ramp.fit.fitted]
        curve.contact_z_m = ramp.fit.contact_z_m
        curve.slope_v_per_m = ramp.fit.slope_V_per_m
    return curve


def calibration_msg(
    node: Node, session: str, run_id: str, tune: ThermalTuneResult, nominal_N_per_m: float
) -> CantileverCalibration:
    """The thermal tune as a CantileverCalibration (details as JSON)."""
    fit, k = tune.fit, tune.spring
    cal = CantileverCalibration(
        session_id=session,
        method="thermal_sho",
        sensitivity_m_per_v=tune.sensitivity_m_per_V,
        sensitivity_stderr_m_per_v=tune.sensitivity_stderr_m_per_V,
        spring_constant_n_per_m=k.spring_constant_N_per_m,
        spring_constant_stderr_n_per_m=k.stderr_N_per_m,
        f0_hz=fit.resonance_Hz,
        f0_stderr_hz=fit.resonance_stderr_Hz,
        q=fit.quality_factor,
        q_stderr=fit.quality_factor_stderr,
        temperature_k=float(tune.config.temperature_K),
        optical_lever_factor=k.optical_lever_factor,
        fit_reduced_chi2=fit.reduced_chi2,
        thermal_record_id=run_id,
    )
    cal.header.stamp = node.get_clock().now().to_msg()
    details = tune.details() | {"spring_constant_nominal_N_per_m": nominal_N_per_m}
    cal.details_json = json.dumps(details)
    return cal


def thermal_blocks(
    node: Node, run_id: str, v: np.ndarray, rate_Hz: float, block_samples: int
) -> Iterator[SignalBlock]:
    """The thermal record as SignalBlocks (one run, block by block, like a run)."""
    stamp = node.get_clock().now().to_msg()
    for i, a in enumerate(range(0, v.size, block_samples)):
        blk = SignalBlock(
            run_id=run_id,
            signal="photodiode",
            unit="V",
            surface="free",
            first_sample_index=a,
            record_start_index=0,
            record_length=v.size,
            sample_rate_hz=float(rate_Hz),
            block_index=i,
            last=a + block_samples >= v.size,
            data=v[a : a + block_samples].tolist(),
        )
        blk.header.stamp = stamp
        yield blk
