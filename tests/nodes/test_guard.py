"""The callback guard: an unexpected exception in a service or action callback is an answer
(success = false, one line), never a dead node; and every node's callbacks are guarded."""

from __future__ import annotations

import ast
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from nbvs_msgs.action import ExecuteWaveform
from rclpy.node import Node

from nbvs_ros.nodes.guard import guarded_action, guarded_service

NODES = Path(__file__).resolve().parents[2] / "nbvs_ros" / "nodes"


def _decorators(cls: ast.ClassDef) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for item in cls.body:
        if isinstance(item, ast.FunctionDef):
            names = set()
            for d in item.decorator_list:
                f = d.func if isinstance(d, ast.Call) else d
                names.add(f.id if isinstance(f, ast.Name) else getattr(f, "attr", ""))
            out[item.name] = names
    return out


def _callbacks(cls: ast.ClassDef) -> list[tuple[int, str, str]]:
    """(line, kind, method name) of every service / action server callback made in ``cls``."""
    found = []
    for call in ast.walk(cls):
        if not isinstance(call, ast.Call):
            continue
        f = call.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if name == "create_service":
            kind, arg = "service", call.args[2] if len(call.args) > 2 else None
        elif name == "ActionServer":
            kind, arg = "action", call.args[3] if len(call.args) > 3 else None
        else:
            continue
        for kw in call.keywords:
            if kw.arg in ("callback", "execute_callback"):
                arg = kw.value
        assert isinstance(arg, ast.Attribute), f"line {call.lineno}: callback is not self.<name>"
        found.append((call.lineno, kind, arg.attr))
    return found


def test_every_service_and_action_callback_of_every_node_is_guarded():
    want = {"service": "guarded_service", "action": "guarded_action"}
    seen, bad = 0, []
    for path in sorted(NODES.glob("*.py")):
        for cls in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(cls, ast.ClassDef):
                continue
            decorators = _decorators(cls)
            for line, kind, method in _callbacks(cls):
                seen += 1
                if want[kind] not in decorators.get(method, set()):
                    bad.append(f"{path.name}:{line}: {cls.name}.{method} lacks @{want[kind]}")
    assert seen >= 6  # 4 services (trajectory x2, estimate, select surface) + 2 actions
    assert not bad, "\n".join(bad)


# -- the guard itself, on a real node over DDS ---------------------------------------------


class Fragile(Node):
    """Answers 'boom' requests by raising, others normally."""

    def __init__(self, context) -> None:
        from nbvs_msgs.srv import GetTrajectory
        from rclpy.action import ActionServer
        from rclpy.callback_groups import ReentrantCallbackGroup

        super().__init__("fragile", context=context)
        self.create_service(GetTrajectory, "/guard_test/get", self.on_get)
        ActionServer(
            self,
            ExecuteWaveform,
            "/guard_test/execute",
            self.execute,
            callback_group=ReentrantCallbackGroup(),
        )

    @guarded_service("get")
    def on_get(self, req, resp):
        if req.waveform_id == "boom":
            return 1 / 0
        resp.success, resp.message = True, f"got {req.waveform_id}"
        return resp

    @guarded_action("execute", ExecuteWaveform.Result)
    def execute(self, handle):
        if handle.request.run_id == "boom":
            np.empty(1)[5]  # IndexError
        handle.succeed()
        return ExecuteWaveform.Result(success=True, message="played", run_id=handle.request.run_id)


def _wait(fut, timeout_s: float = 30.0):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout_s), "no answer"
    return fut.result()


@pytest.mark.ros
@pytest.mark.fault
def test_unexpected_exceptions_become_answers_over_dds(ros_context, executor):
    from nbvs_msgs.srv import GetTrajectory

    from nbvs_ros.nodes.actions import SafeActionClient

    server = Fragile(ros_context)
    executor.add_node(server)
    client = Node("guard_probe", context=ros_context)
    executor.add_node(client)
    srv = client.create_client(GetTrajectory, "/guard_test/get")
    act = SafeActionClient(client, ExecuteWaveform, "/guard_test/execute")
    assert srv.wait_for_service(timeout_sec=30) and act.wait_for_server(timeout_sec=30)

    resp = _wait(srv.call_async(GetTrajectory.Request(waveform_id="boom")))
    assert not resp.success
    assert "get failed unexpectedly" in resp.message and "ZeroDivisionError" in resp.message
    assert "\n" not in resp.message
    resp = _wait(srv.call_async(GetTrajectory.Request(waveform_id="next")))
    assert resp.success and resp.message == "got next"

    gh = _wait(act.send_goal_async(ExecuteWaveform.Goal(run_id="boom")))
    res = _wait(gh.get_result_async())
    from action_msgs.msg import GoalStatus

    assert res.status == GoalStatus.STATUS_ABORTED
    assert not res.result.success and "IndexError" in res.result.message
    gh = _wait(act.send_goal_async(ExecuteWaveform.Goal(run_id="fine")))
    res = _wait(gh.get_result_async())
    assert res.status == GoalStatus.STATUS_SUCCEEDED and res.result.message == "played"


# -- unsafe ids in goals of the real learner and driver --------------------------------------


@pytest.mark.ros
@pytest.mark.fault
def test_learner_refuses_an_unsafe_session_id(inproc):
    from nbvs_msgs.action import LearnTrajectory

    from nbvs_ros.graph import Topics
    from nbvs_ros.nodes.actions import SafeActionClient

    inproc.start("miic_learner")
    node = inproc.client
    act = SafeActionClient(node, LearnTrajectory, Topics.LEARN)
    assert act.wait_for_server(timeout_sec=60)
    goal = LearnTrajectory.Goal(session_id="../../tmp/evil", max_iterations=1)
    gh = _wait(act.send_goal_async(goal))
    res = _wait(gh.get_result_async(), 60.0).result
    assert not res.success
    assert "session_id '../../tmp/evil'" in res.message and "'..'" in res.message, res.message


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.fault
def test_driver_refuses_an_unsafe_run_id_and_plays_nothing(inproc):
    from nbvs_msgs.msg import SignalBlock, Waveform

    from nbvs_ros.graph import COMMAND_QOS, Topics
    from nbvs_ros.msgconv import to_float_array

    inproc.start("sim_plant", "z_piezo_driver")
    node = inproc.client
    played: list[str] = []
    node.create_subscription(
        SignalBlock, Topics.COMMAND, lambda m: played.append(m.run_id), COMMAND_QOS.profile()
    )
    client = inproc.session_client()
    client.activate("z_piezo_driver")
    wf = Waveform(waveform_id="t", kind="miic_input", unit="V", sample_rate_hz=50e3)
    wf.samples = to_float_array(np.full(5000, 1.0))
    results = {}
    for run_id in ("/tmp/evil-run", "fine-run"):
        goal = ExecuteWaveform.Goal(run_id=run_id, surface="soft", waveform=wf, preroll_s=0.0)
        gh = _wait(client.exec_client.send_goal_async(goal))
        assert gh.accepted
        results[run_id] = _wait(gh.get_result_async(), 60.0).result
    bad = results["/tmp/evil-run"]
    assert not bad.success and "run_id '/tmp/evil-run'" in bad.message, bad.message
    assert results["fine-run"].success, (
        results["fine-run"].message + "\nsim_plant log:\n" + inproc.log("sim_plant")[-2000:]
    )
    time.sleep(0.5)
    assert "fine-run" in played and "/tmp/evil-run" not in played
