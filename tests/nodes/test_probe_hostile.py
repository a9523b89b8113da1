"""probe_controller's goals over DDS, where the graph matters: arbitration and the adapter.

The procedures' own decisions (hostile goal values, a setpoint above the force limit, an
approach or a thermal tune in contact, absurd sensitivities, the order of steps) are tested
below ROS in tests/core/test_approach.py, test_ramp.py and test_thermal_tune.py.  Here:
two goals at once, goals during another goal or a session step, a withdraw during a run, a
dead server's latched status, the session ids and surfaces of goals, a full calibration
through the adapter, and the deflection_sensor's and the rig's refusals.

The nodes run in this process (sim_plant, xy_stage, deflection_sensor, probe_controller on
their own executor, the test's client on the ``executor`` fixture), over real DDS on the
test's domain.  Every hostile request must be answered with one line naming the problem
(goal refused or aborted with a message), and the nodes must still serve a good request
afterwards (and their executor must not have crashed).

Truths: the simulated rig's geometry (``surface_position_m``: the tip starts that far above
the surface at stage z 0), the stage's latched position, and the deflection sensor's
F = K_t C_t V (Eq. 6) with the values the test set.
"""

from __future__ import annotations

import math
import threading
import time
import uuid

import numpy as np
import pytest
from action_msgs.msg import GoalInfo, GoalStatus, GoalStatusArray
from geometry_msgs.msg import PointStamped
from nbvs_msgs.action import Approach, CalibrateSensitivity, ThermalTune, Withdraw
from nbvs_msgs.msg import ForceCurve, SignalBlock
from nbvs_msgs.srv import AcquireSignal, MoveStage, SelectSurface
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter as NodeParameter

from nbvs_ros.graph import ACTION_STATUS_QOS, BLOCK_QOS, CALIBRATION_QOS, LATCHED_QOS, Topics
from nbvs_ros.nodes.compliance_estimator import ComplianceEstimator
from nbvs_ros.nodes.deflection_sensor import DeflectionSensor
from nbvs_ros.nodes.probe_controller import ProbeController
from nbvs_ros.nodes.sim_plant import SimPlant
from nbvs_ros.nodes.xy_stage import XyStage
from tests.helpers.services import call_answered, lifecycle_transition

pytestmark = [pytest.mark.ros]

GAP = 100e-9  # the tip starts 100 nm above the surface: a short approach
K_T, C_T = 0.08, 70e-9
PLANT = {
    "surface_position_m": GAP,
    "spring_constant_n_per_m": K_T,
    "sensitivity_m_per_v": C_T,
    "noise_v_rms": 0.2e-3,
    "hard_reference_x_m": 2.5e-3,
}
SENSOR = {"spring_constant_n_per_m": K_T, "sensitivity_m_per_v": C_T}
PROBE = {
    "rig_timeout_s": 5.0,
    "thermal_duration_s": 0.2,
    "thermal_sample_rate_hz": 100e3,
    "withdraw_distance_m": 300e-9,
}
NODES = {
    "sim_plant": SimPlant,
    "xy_stage": XyStage,
    "deflection_sensor": DeflectionSensor,
    "probe_controller": ProbeController,
    "compliance_estimator": ComplianceEstimator,
}
#: Threads of the rig's executor: a probe goal blocks one, its stage move another, while the
#: plant's and the stage's callbacks still need theirs.
RIG_THREADS = 8


def _wait(fut, timeout: float = 60.0):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), "no answer"
    return fut.result()


def _until(pred, timeout: float = 30.0, poll: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(poll)
    return pred()


class InProcessNodes:
    """Nodes built in this process on ``context``, spun by their own executor thread."""

    def __init__(self, context, params: dict[str, dict]) -> None:
        self.executor = MultiThreadedExecutor(num_threads=RIG_THREADS, context=context)
        self.nodes: dict[str, Node] = {}
        self.crashed: list[BaseException] = []
        try:
            for name, values in params.items():
                overrides = [NodeParameter(k, value=v) for k, v in values.items()]
                self.nodes[name] = NODES[name](context=context, parameter_overrides=overrides)
                self.executor.add_node(self.nodes[name])
        except BaseException:
            self.stop()
            raise
        self.thread = threading.Thread(target=self._spin, daemon=True, name="rig-executor")
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except BaseException as exc:  # a callback raised: the node would have died
            self.crashed.append(exc)

    def alive(self) -> bool:
        """No node died: the executor still spins and no callback raised out of it."""
        return self.thread.is_alive() and not self.crashed

    def stop(self) -> None:
        for node in reversed(list(self.nodes.values())):
            hook = getattr(node, "before_shutdown", None)
            if hook is not None:
                hook()
        self.executor.shutdown(timeout_sec=5.0)
        if getattr(self, "thread", None) is not None:
            self.thread.join(timeout=10.0)
        for node in self.nodes.values():
            node.destroy_node()


@pytest.fixture
def start_nodes(ros_context):
    """``start_nodes(**overrides)``: the probe's rig in this process (sim_plant, xy_stage,
    deflection_sensor, probe_controller) with the test's parameters; ``nodes=(...)`` picks
    others (each with its own overrides)."""
    started: list[InProcessNodes] = []

    def start(nodes=("sim_plant", "xy_stage", "deflection_sensor", "probe_controller"), **over):
        params = {
            "sim_plant": PLANT,
            "xy_stage": {"settle_s": 0.0},
            "deflection_sensor": SENSOR,
            "probe_controller": PROBE,
        }
        for name, values in over.items():
            params[name] = {**params.get(name, {}), **values}
        group = InProcessNodes(ros_context, {n: params.get(n, {}) for n in nodes})
        started.append(group)
        return group

    try:
        yield start
    finally:
        for group in started:
            group.stop()


class Rig:
    """The test's node: the four probe actions, select_surface, the stage position."""

    def __init__(self, ros_context, executor) -> None:
        self.node = Node(f"hostile_{uuid.uuid4().hex[:6]}", context=ros_context)
        executor.add_node(self.node)
        self.types = {
            "approach": Approach,
            "sens": CalibrateSensitivity,
            "thermal": ThermalTune,
            "withdraw": Withdraw,
        }
        self.clients = {
            "approach": ActionClient(self.node, Approach, Topics.APPROACH),
            "sens": ActionClient(self.node, CalibrateSensitivity, Topics.CALIBRATE_SENSITIVITY),
            "thermal": ActionClient(self.node, ThermalTune, Topics.THERMAL_TUNE),
            "withdraw": ActionClient(self.node, Withdraw, Topics.WITHDRAW),
        }
        self.select_cli = self.node.create_client(SelectSurface, Topics.SELECT_SURFACE)
        self.move_cli = self.node.create_client(MoveStage, Topics.STAGE_MOVE)
        self.positions: list = []
        self.node.create_subscription(
            PointStamped, Topics.STAGE_POSITION, self.positions.append, LATCHED_QOS.profile()
        )
        for c in self.clients.values():
            assert c.wait_for_server(timeout_sec=60.0), "probe_controller not up"

    def select(self, surface: str) -> None:
        assert self.select_cli.wait_for_service(timeout_sec=60.0)
        r = _wait(self.select_cli.call_async(SelectSurface.Request(surface=surface)))
        assert r.success, r.message
        assert _until(
            lambda: self.positions and self.positions[-1].header.frame_id == surface, 10.0
        )

    def z(self) -> float:
        return self.positions[-1].point.z

    def move_z(self, z: float) -> None:
        assert self.move_cli.wait_for_service(timeout_sec=60.0)
        req = MoveStage.Request(axes="z", z_m=z, max_speed_m_per_s=1e-3)
        r = _wait(self.move_cli.call_async(req))
        assert r.success, r.message

    def send(self, which: str, feedback=None, **fields):
        goal = self.types[which].Goal(**fields)
        return self.clients[which].send_goal_async(goal, feedback_callback=feedback)

    def goal(self, which: str, timeout: float = 60.0, **fields):
        """(accepted, result or None, final status)."""
        gh = _wait(self.send(which, **fields), timeout)
        if not gh.accepted:
            return False, None, None
        res = _wait(gh.get_result_async(), timeout)
        return True, res.result, res.status


def _refused(rig: Rig, which: str, expect: str, **fields) -> str:
    """The goal is accepted and aborted with one line containing ``expect``; that line."""
    accepted, result, status = rig.goal(which, **fields)
    assert accepted, (which, fields)
    assert status == GoalStatus.STATUS_ABORTED and not result.success, (fields, result)
    assert expect in result.message, (fields, result.message)
    assert "\n" not in result.message and "Traceback" not in result.message
    return result.message


def _approach_ok(rig: Rig, surface: str = "soft", **fields):
    accepted, res, status = rig.goal("approach", surface=surface, setpoint_n=3e-9, **fields)
    assert accepted and status == GoalStatus.STATUS_SUCCEEDED and res.success, res
    assert res.contact_z_m == pytest.approx(GAP, abs=20e-9), res.message
    return res


def _withdraw_ok(rig: Rig, **fields) -> float:
    accepted, res, status = rig.goal("withdraw", **fields)
    assert accepted and status == GoalStatus.STATUS_SUCCEEDED and res.success, res
    return res.z_m


def test_goal_ids_surfaces_and_values_reach_the_procedures(
    ros_context, executor, start_nodes
) -> None:
    """What the adapter reads from a goal: its session id (checked: it names records), its
    surface, and one hostile value per action (the procedures refuse the rest, below ROS)."""
    nodes = start_nodes()
    rig = Rig(ros_context, executor)
    rig.select("soft")
    long_id = "a" * 300
    for which, fields, expect in (
        ("approach", dict(surface="../etc"), "surface '../etc' must be 'soft', 'hard'"),
        ("approach", dict(session_id="../escape"), "contains '..'"),
        ("approach", dict(session_id="a/b"), "contains characters other than"),
        ("approach", dict(session_id=long_id), "is 300 characters long"),
        ("approach", dict(setpoint_n=math.nan), "setpoint_n = nan"),
        ("approach", dict(setpoint_n=1e-3), "force_limit_n = 5e-08 N"),
        ("approach", dict(max_speed_m_per_s=-1e-6), "max_speed_m_per_s = -1e-06"),
        ("approach", dict(max_travel_m=1.0), "max_travel_m = 1.0 must lie in (0, 1e-3]"),
        ("sens", dict(session_id="x/../../y"), "session_id"),
        ("sens", dict(session_id="b" * 300), "is 300 characters long"),
        ("sens", dict(max_force_n=1e-6), "force_limit_n = 5e-08 N; ask for at most 5e-08 N"),
        ("sens", dict(points=7), "points = 7 must lie in [8, 10000]"),
        ("thermal", dict(session_id="../../tmp/x"), "contains '..'"),
        ("thermal", dict(session_id="c" * 300), "is 300 characters long"),
        ("thermal", dict(temperature_k=math.nan), "temperature_k = nan"),
        ("thermal", dict(sensitivity_m_per_v=1.0), "sensitivity 1.0 m/V"),
        ("withdraw", dict(distance_m=math.nan), "distance_m = nan"),
    ):
        _refused(rig, which, expect, **fields)
        assert rig.z() == pytest.approx(0.0, abs=1e-12), fields  # nothing moved
    assert _withdraw_ok(rig, distance_m=1e-6) == pytest.approx(-1e-6, abs=1e-12)
    # lifting the tip is always safe: a hostile session id (only a label) does not stop it
    assert _withdraw_ok(rig, distance_m=1e-6, session_id="../x") == pytest.approx(-2e-6, abs=1e-12)
    assert nodes.alive()


def test_calibration_through_the_adapter_and_the_order_of_steps(
    ros_context, executor, start_nodes
) -> None:
    nodes = start_nodes()
    rig = Rig(ros_context, executor)
    curves: list = []
    rig.node.create_subscription(
        ForceCurve, Topics.CAL_FORCE_CURVE, curves.append, CALIBRATION_QOS.profile()
    )
    # without any approach: refused, the fix named
    rig.select("hard")
    _refused(rig, "sens", "run /nbvs/approach on it first", session_id="cal")
    # on the soft surface (after an approach there): the hard reference is named; the tip
    # is in contact, so a thermal tune is refused
    rig.select("soft")
    _approach_ok(rig)
    _refused(rig, "sens", "needs the hard reference", session_id="cal")
    _refused(rig, "thermal", "withdraw before a thermal tune", session_id="th")
    _withdraw_ok(rig)
    rig.select("hard")
    _approach_ok(rig, surface="hard")
    z = rig.z()
    _refused(rig, "sens", "max_force_n = inf", max_force_n=math.inf)
    assert rig.z() == pytest.approx(z, abs=1e-12)
    accepted, res, status = rig.goal("sens", session_id="cal")
    assert accepted and res.success, res.message
    # the rigid reference: the photodiode follows the stage with slope 1 / C_t
    assert res.sensitivity_m_per_v == pytest.approx(C_T, rel=0.02), res.message
    assert res.curve.curve_id == "cal-sensitivity" and res.curve.surface == "hard"
    assert sum(res.curve.fitted) >= 4 and len(res.curve.z_m) == len(res.curve.photodiode_v)
    assert _until(lambda: curves, 10.0) and curves[-1].curve_id == "cal-sensitivity"
    _withdraw_ok(rig)
    accepted, res, status = rig.goal("thermal", session_id="th")
    assert accepted and res.success, res.message
    assert res.calibration.thermal_record_id == "th-thermal"
    assert res.calibration.spring_constant_n_per_m > 0
    assert nodes.alive()


def test_thermal_after_a_cancel_in_contact_is_refused(ros_context, executor, start_nodes) -> None:
    """An approach cancelled once the tip touched leaves it pressing on the surface: a
    thermal tune then must be refused like after a finished approach."""
    nodes = start_nodes(probe_controller={"approach_max_step_m": 2e-9})
    rig = Rig(ros_context, executor)
    rig.select("soft")
    box: dict = {}

    def on_feedback(fb) -> None:
        if fb.feedback.in_contact and "gh" in box and "cancel" not in box:
            box["cancel"] = box["gh"].cancel_goal_async()

    fut = rig.send("approach", feedback=on_feedback, surface="soft", setpoint_n=20e-9)
    box["gh"] = gh = _wait(fut)
    assert gh.accepted
    res = _wait(gh.get_result_async())
    assert res.status == GoalStatus.STATUS_CANCELED, res.result.message
    assert rig.z() > GAP  # the tip is past the surface
    _refused(rig, "thermal", "withdraw before a thermal tune", session_id="th")
    _withdraw_ok(rig)
    assert nodes.alive()


def test_cancel_mid_approach_then_concurrent_goals(ros_context, executor, start_nodes) -> None:
    # the surface far away: the approach runs long enough to be cancelled and raced
    nodes = start_nodes(
        sim_plant={"surface_position_m": 2e-6}, probe_controller={"approach_max_step_m": 5e-9}
    )
    rig = Rig(ros_context, executor)
    rig.select("soft")
    feedback: list = []
    gh = _wait(rig.send("approach", feedback=feedback.append, setpoint_n=3e-9))
    assert gh.accepted
    assert _until(lambda: len(feedback) >= 3, 30.0)
    # a second goal while one is in progress: refused (any of the exclusive ones)
    for which in ("approach", "sens", "thermal"):
        assert not _wait(rig.send(which, session_id="second")).accepted, which
    _wait(gh.cancel_goal_async())
    res = _wait(gh.get_result_async())
    assert res.status == GoalStatus.STATUS_CANCELED and not res.result.success
    assert "cancelled" in res.result.message
    # the node keeps serving: a withdraw, then a full approach
    z_cancel = rig.z()
    assert 0 < z_cancel < 2e-6
    assert _withdraw_ok(rig) == pytest.approx(z_cancel - 300e-9, abs=1e-12)
    # the full approach from 200 nm below the surface: out of contact a step is at most
    # (1/2) 0.2 F_sp / K = 3.75 nm, and ~600 steps from the withdrawn z are ~600 stage and
    # rig round trips (minutes on a loaded machine) that test nothing more
    rig.move_z(1.8e-6)
    accepted, res2, status = rig.goal("approach", setpoint_n=3e-9, max_travel_m=5e-6)
    assert accepted and res2.success, res2.message
    assert res2.contact_z_m == pytest.approx(2e-6, abs=20e-9)
    assert nodes.alive()


def test_two_goals_sent_at_once_run_one(ros_context, executor, start_nodes) -> None:
    """Two approaches sent back to back (no wait between): one is accepted, the other
    refused - two accepted would run one after the other, the second pressing the tip in
    from the first's setpoint as if that were free."""
    nodes = start_nodes()
    rig = Rig(ros_context, executor)
    rig.select("soft")
    futs = [rig.send("approach", setpoint_n=3e-9, session_id=f"twin{i}") for i in range(2)]
    handles = [_wait(f) for f in futs]
    accepted = [h for h in handles if h.accepted]
    assert len(accepted) == 1, [h.accepted for h in handles]
    res = _wait(accepted[0].get_result_async())
    assert res.result.success, res.result.message
    assert nodes.alive()


def _executing() -> GoalStatusArray:
    status = GoalStatus(status=GoalStatus.STATUS_EXECUTING, goal_info=GoalInfo())
    status.goal_info.goal_id.uuid = np.frombuffer(uuid.uuid4().bytes, dtype=np.uint8)
    return GoalStatusArray(status_list=[status])


def test_busy_learner_refuses_probe_goals_but_not_withdraw(
    ros_context, executor, start_nodes
) -> None:
    nodes = start_nodes()
    rig = Rig(ros_context, executor)
    rig.select("soft")
    # a learner goal in progress, as its status topic says (a live publisher of it)
    pub = rig.node.create_publisher(
        GoalStatusArray, f"{Topics.LEARN}/_action/status", ACTION_STATUS_QOS.profile()
    )
    pub.publish(_executing())
    time.sleep(1.0)
    for which, fields in (
        ("approach", dict(setpoint_n=3e-9)),
        ("sens", {}),
        ("thermal", {}),
    ):
        assert not _wait(rig.send(which, **fields)).accepted, which
    # withdraw is never refused: accepted, it waits for the run to end (the stage moves
    # only between runs), then lifts the tip
    gh = _wait(rig.send("withdraw"))
    assert gh.accepted
    time.sleep(1.0)
    pub.publish(GoalStatusArray(status_list=[]))  # the learner done
    res = _wait(gh.get_result_async())
    assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.message
    assert res.result.z_m == pytest.approx(-300e-9, abs=1e-12)
    time.sleep(0.5)
    accepted, res, _ = rig.goal("approach", setpoint_n=3e-9, max_travel_m=1e-6)
    assert accepted and res.success, res and res.message
    assert nodes.alive()


def test_a_dead_learners_latched_status_does_not_block(ros_context, executor, start_nodes):
    """A learner that died mid-goal leaves "executing" latched on its status topic: with no
    publisher left it is not busy (else a dead learner would keep the tip from being used or
    withdrawn), for probe_controller and xy_stage alike (one busy watcher)."""
    nodes = start_nodes()
    rig = Rig(ros_context, executor)
    rig.select("soft")
    ghost = Node(f"ghost_learner_{uuid.uuid4().hex[:6]}", context=ros_context)
    executor.add_node(ghost)
    pub = ghost.create_publisher(
        GoalStatusArray, f"{Topics.LEARN}/_action/status", ACTION_STATUS_QOS.profile()
    )
    pub.publish(_executing())
    probe = nodes.nodes["probe_controller"]
    stage = nodes.nodes["xy_stage"]
    assert _until(lambda: probe.goals.busy.busy() and stage.busy.busy(), 10.0)
    assert not _wait(rig.send("approach", setpoint_n=3e-9)).accepted
    ghost.destroy_publisher(pub)  # the learner's process is gone; its last status stays
    assert _until(lambda: not probe.goals.busy.busy() and not stage.busy.busy(), 10.0)
    assert probe.goals.busy.active[Topics.LEARN]  # the latched status still says executing
    _approach_ok(rig)
    assert nodes.alive()


# -- deflection_sensor: calibration settable between runs only ------------------------------
def _set(node, name: str, value: float, target: str = "deflection_sensor"):
    cli = node.create_client(SetParameters, f"/{target}/set_parameters")
    assert cli.wait_for_service(timeout_sec=60.0)
    p = Parameter(
        name=name,
        value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)),
    )
    r = call_answered(cli, SetParameters.Request(parameters=[p]), f"set {name}").results[0]
    node.destroy_client(cli)
    return r


def _lifecycle(node, target: str, *transitions: int) -> None:
    for t in transitions:
        assert lifecycle_transition(node, target, t), t


def _block(run_id: str, first: int, data, last: bool, index: int):
    return SignalBlock(
        run_id=run_id,
        signal="photodiode",
        unit="V",
        surface="soft",
        first_sample_index=first,
        record_start_index=0,
        record_length=8,
        sample_rate_hz=50e3,
        block_index=index,
        last=last,
        data=list(map(float, data)),
    )


@pytest.mark.parametrize(
    "target", ["deflection_sensor", "compliance_estimator"], ids=["sensor", "est"]
)
def test_calibration_parameter_sets_refuse_nonsense(
    target, ros_context, executor, start_nodes
) -> None:
    nodes = start_nodes(nodes=(target,), deflection_sensor={})
    node = Node("hostile_params", context=ros_context)
    executor.add_node(node)
    for name, value in (
        ("spring_constant_n_per_m", math.nan),
        ("spring_constant_n_per_m", 0.0),
        ("spring_constant_n_per_m", -0.08),
        ("spring_constant_n_per_m", math.inf),
        ("sensitivity_m_per_v", math.nan),
        ("sensitivity_m_per_v", 0.0),
        ("sensitivity_m_per_v", -70e-9),
        ("spring_constant_stderr_n_per_m", -1e-3),
        ("spring_constant_stderr_n_per_m", math.nan),
        ("sensitivity_stderr_m_per_v", -1e-9),
        ("sensitivity_stderr_m_per_v", math.inf),
    ):
        r = _set(node, name, value, target)
        assert not r.successful, (name, value)
        # one line naming the parameter (rclpy's range check or the node's own)
        assert name in r.reason and "\n" not in r.reason, r.reason
    r = _set(node, "spring_constant_n_per_m", 0.08, target)
    assert r.successful, r.reason
    assert nodes.alive()


def test_sensor_calibration_change_is_refused_while_a_run_streams(
    ros_context, executor, start_nodes
) -> None:
    nodes = start_nodes(
        nodes=("deflection_sensor",),
        deflection_sensor={"spring_constant_n_per_m": 0.1, "sensitivity_m_per_v": 5e-8},
    )
    node = Node("hostile_stream", context=ros_context)
    executor.add_node(node)
    forces: list = []
    node.create_subscription(SignalBlock, Topics.FORCE, forces.append, BLOCK_QOS.profile())
    pub = node.create_publisher(SignalBlock, Topics.PHOTODIODE, BLOCK_QOS.profile())
    _lifecycle(node, "deflection_sensor", 1, 3)  # configure, activate
    assert _until(lambda: pub.get_subscription_count() > 0 and node.count_publishers(Topics.FORCE))
    v = np.arange(1.0, 9.0)
    pub.publish(_block("run-a", 0, v[:4], False, 0))
    assert _until(lambda: len(forces) == 1, 10.0)
    r = _set(node, "sensitivity_m_per_v", 7e-8)
    assert not r.successful and "run run-a streams" in r.reason, r.reason
    pub.publish(_block("run-a", 4, v[4:], True, 1))
    assert _until(lambda: len(forces) == 2, 10.0)
    # run-a in one calibration throughout: F = K C V with K = 0.1 N/m, C = 50 nm/V
    got = np.concatenate([np.asarray(f.data, dtype=float) for f in forces])
    assert got == pytest.approx(0.1 * 5e-8 * v, rel=1e-12)
    # between runs: accepted, and the next run uses it
    r = _set(node, "sensitivity_m_per_v", 7e-8)
    assert r.successful, r.reason
    pub.publish(_block("run-b", 0, v, True, 0))
    assert _until(lambda: len(forces) == 3, 10.0)
    assert np.asarray(forces[-1].data) == pytest.approx(0.1 * 7e-8 * v, rel=1e-12)
    assert nodes.alive()


def test_acquire_refuses_unsafe_run_ids(ros_context, executor, start_nodes) -> None:
    """The record's run id travels on (published thermal blocks, log lines): checked like
    every id that enters the graph."""
    nodes = start_nodes(nodes=("sim_plant",))
    node = Node("hostile_acquire", context=ros_context)
    executor.add_node(node)
    cli = node.create_client(AcquireSignal, Topics.RIG_ACQUIRE)
    assert cli.wait_for_service(timeout_sec=60.0)
    for run_id, expect in (
        ("../../etc/x", "contains '..'"),
        ("a/b", "contains characters other than"),
        ("x" * 300, "is 300 characters long"),
        ("line\nbreak", "contains characters other than"),
        ("", "is empty"),
    ):
        req = AcquireSignal.Request(run_id=run_id, sample_rate_hz=50e3, n_samples=100)
        r = _wait(cli.call_async(req))
        assert not r.success and expect in r.message and "run_id" in r.message, r.message
        assert "\n" not in r.message
    r = _wait(
        cli.call_async(AcquireSignal.Request(run_id="ok-1", sample_rate_hz=50e3, n_samples=100))
    )
    assert r.success and r.record.run_id == "ok-1", r.message
    assert nodes.alive()
