"""The session orchestrator: one NBVS measurement as ordinary service and action calls.

generate trajectory -> activate driver and sensor -> select soft -> learn (MIIC) -> select hard
-> replay the learned input -> estimate.  Every step is a call a lab script could make too.
While waiting, ``check_alive`` is polled (a dead node process, a node gone from the graph):
the session then fails within about a second with a message naming the node.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nbvs_msgs.action import ExecuteWaveform, LearnTrajectory
from nbvs_msgs.msg import IterationReport, RigParameters, TrajectorySpec
from nbvs_msgs.srv import EstimateCompliance, GenerateTrajectory, SelectSurface
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from std_msgs.msg import String

from .nodes.actions import SafeActionClient as ActionClient
from .nodes.blocks import EVENT_QOS, LATCHED_QOS, Topics

LIFECYCLE_NODES = ("deflection_sensor", "z_piezo_driver")
#: Block streams that must be connected end to end before the first run: topic ->
#: (publishing nodes, subscribing nodes).  The rig side of /nbvs/piezo/command and
#: /nbvs/raw/photodiode is the sim_plant here and the DAQ backend's node on a real rig.
STREAM_LINKS = {
    Topics.PHOTODIODE: ({"sim_plant"}, {"deflection_sensor", "z_piezo_driver"}),
    Topics.COMMAND: ({"z_piezo_driver"}, {"sim_plant"}),
    Topics.FORCE: ({"deflection_sensor"}, {"miic_learner", "compliance_estimator"}),
    Topics.DEFLECTION: ({"deflection_sensor"}, {"compliance_estimator"}),
}
#: Nodes whose parameters are stored with every session (rig parameters, calibration).
PARAMETER_NODES = ("sim_plant", "trajectory_server", "deflection_sensor", "z_piezo_driver",
                   "miic_learner", "compliance_estimator", "recorder")
ROS_INTERNAL_PARAMETERS = ("use_sim_time", "start_type_description_service")
REQUIRED_NODES = ("trajectory_server", "miic_learner", "z_piezo_driver", "deflection_sensor",
                  "compliance_estimator")


class SessionError(RuntimeError):
    """The session cannot go on; the message names the step and the node."""


@dataclass
class SessionOptions:
    session_id: str
    spec: TrajectorySpec = field(default_factory=TrajectorySpec)
    max_iterations: int = 6
    target_e2_percent: float = 0.0
    order: int = 4
    method: str = "joint"
    preroll_s: float = 1.0
    step_timeout_s: float = 300.0


class SessionClient:
    """Drives a running graph through one session from a node spun elsewhere."""

    def __init__(self, node: Node, check_alive: Callable[[], None],
                 say: Callable[[str], None] = print) -> None:
        self.node = node
        self.check_alive = check_alive
        self.say = say
        self.learn_client = ActionClient(node, LearnTrajectory, Topics.LEARN)
        self.exec_client = ActionClient(node, ExecuteWaveform, Topics.EXECUTE)
        self.gen = node.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)
        self.select_srv = node.create_client(SelectSurface, Topics.SELECT_SURFACE)
        self.estimate_srv = node.create_client(EstimateCompliance, Topics.ESTIMATE)
        self.pub_session = node.create_publisher(String, Topics.SESSION, EVENT_QOS)
        self.pub_rig = node.create_publisher(RigParameters, Topics.RIG, LATCHED_QOS)
        self.recorder_status: dict = {}
        self._inflight = None  # goal handle of the action in progress (cancelled on failure)
        self._status_cond = threading.Condition()
        node.create_subscription(String, Topics.RECORDER_STATUS, self._on_status, LATCHED_QOS)

    # -- recorder -----------------------------------------------------------------------------
    def _on_status(self, msg) -> None:
        with self._status_cond:
            self.recorder_status = json.loads(msg.data)
            self._status_cond.notify_all()

    def has_recorder(self) -> bool:
        return "recorder" in self.node.get_node_names()

    def _wait_status(self, session_id: str, state: str, timeout_s: float) -> dict:
        deadline = time.monotonic() + timeout_s
        with self._status_cond:
            while True:
                st = self.recorder_status
                if st.get("session_id") == session_id and st.get("state") in (state, "error"):
                    if st["state"] == "error":
                        raise SessionError(f"recorder: {st.get('error')}")
                    return st
                self.check_alive()
                if time.monotonic() > deadline:
                    raise SessionError(f"recorder did not report {state!r} for session "
                                       f"{session_id} within {timeout_s:g} s")
                self._status_cond.wait(0.2)

    def start_recording(self, session_id: str, options: dict) -> str:
        """Open the session's bag (if a recorder runs); returns the bag path or ''."""
        if not self.has_recorder():
            self.say("no recorder in the graph: this session is not recorded")
            return ""
        deadline = time.monotonic() + 15.0
        while self.pub_session.get_subscription_count() < 1:
            self.check_alive()
            if time.monotonic() > deadline:
                raise SessionError("recorder does not subscribe /nbvs/session")
            time.sleep(0.05)
        # The event is volatile and the recorder's match may lag ours: repeat it until the
        # recorder answers (it ignores a start for the session it is already recording).
        st = {}
        for _ in range(15):
            self.event("start", session_id, options=options)
            try:
                st = self._wait_status(session_id, "recording", 1.0)
                break
            except SessionError as exc:
                if "recorder:" in str(exc):
                    raise
        if not st:
            raise SessionError(f"recorder did not open a bag for session {session_id} "
                               "within 15 s")
        self.say(f"recording to {st['bag']}")
        return st["bag"]

    def stop_recording(self, session_id: str, summary: dict) -> dict:
        self.event("end", session_id, summary=summary)
        return self._wait_status(session_id, "closed", 30.0)

    def event(self, kind: str, session_id: str, **data) -> None:
        self.pub_session.publish(String(data=json.dumps(
            {"event": kind, "session_id": session_id, **data})))

    def publish_rig_parameters(self, session_id: str, cutoff_hz: float) -> dict:
        """Read every node's parameters and latch them (with the calibration) on /nbvs/rig."""
        params = {name: self.node_parameters(name) for name in PARAMETER_NODES
                  if name in self.node.get_node_names()}
        sensor = params.get("deflection_sensor", {})
        est = params.get("compliance_estimator", {})
        drv = params.get("z_piezo_driver", {})
        msg = RigParameters(
            session_id=session_id,
            spring_constant_n_per_m=float(sensor.get("spring_constant_n_per_m", 0.0)),
            sensitivity_m_per_v=float(sensor.get("sensitivity_m_per_v", 0.0)),
            tip_radius_m=float(est.get("tip_radius_m", 0.0)),
            poisson_ratio=float(est.get("poisson_ratio", 0.0)),
            sample_rate_hz=float(drv.get("sample_rate_hz", 0.0)), cutoff_hz=cutoff_hz,
            backend=str(drv.get("backend", "")), parameters_json=json.dumps(params))
        self.pub_rig.publish(msg)
        return params

    def node_parameters(self, name: str) -> dict:
        lst = self.node.create_client(ListParameters, f"/{name}/list_parameters")
        get = self.node.create_client(GetParameters, f"/{name}/get_parameters")
        try:
            names = self.call(lst, ListParameters.Request(),
                              f"{name} list_parameters").result.names
            names = [n for n in names if n not in ROS_INTERNAL_PARAMETERS]
            vals = self.call(get, GetParameters.Request(names=names),
                             f"{name} get_parameters").values
            return {n: parameter_value_to_python(v) for n, v in zip(names, vals, strict=True)}
        finally:
            self.node.destroy_client(lst)
            self.node.destroy_client(get)

    # -- waiting with liveness checks ---------------------------------------------------------
    def wait(self, future, timeout_s: float, what: str):
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + timeout_s
        while not done.wait(0.2):
            self.check_alive()
            if time.monotonic() > deadline:
                raise SessionError(f"{what}: no answer within {timeout_s:g} s")
        return future.result()

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Wait until every service and action server of the graph is discoverable."""
        deadline = time.monotonic() + timeout_s
        pending = {
            "trajectory_server (/nbvs/generate_trajectory)": self.gen.service_is_ready,
            "sim_plant or rig (/nbvs/select_surface)": self.select_srv.service_is_ready,
            "compliance_estimator (/nbvs/estimate_compliance)": self.estimate_srv.service_is_ready,
            "miic_learner (/nbvs/learn_trajectory)": self.learn_client.server_is_ready,
            "z_piezo_driver (/nbvs/execute_waveform)": self.exec_client.server_is_ready,
        }
        self._wait_all(pending, deadline, timeout_s)

    def wait_streams(self, timeout_s: float = 30.0) -> None:
        """Wait until every block stream is connected end to end (after activation)."""
        pending = {
            f"{topic} ({', '.join(sorted(pubs))} -> {', '.join(sorted(subs))})":
                (lambda t=topic, p=pubs, s=subs: self._linked(t, p, s))
            for topic, (pubs, subs) in STREAM_LINKS.items()}
        self._wait_all(pending, time.monotonic() + timeout_s, timeout_s)
        # Endpoint discovery reaches every participant at slightly different times: a short
        # settle keeps the first blocks of the first run from racing the last matches.
        time.sleep(0.5)

    def _wait_all(self, pending: dict, deadline: float, timeout_s: float) -> None:
        while pending:
            self.check_alive()
            pending = {k: v for k, v in pending.items() if not v()}
            if pending and time.monotonic() > deadline:
                raise SessionError("graph not ready after "
                                   f"{timeout_s:g} s; missing: {', '.join(pending)}")
            time.sleep(0.1)

    def _linked(self, topic: str, pubs: set[str], subs: set[str]) -> bool:
        if self.has_recorder():
            subs = subs | {"recorder"}
        have_p = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
        have_s = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
        if "sim_plant" in pubs | subs and "sim_plant" not in have_p | have_s:
            # A real rig: whatever node drives the DAQ stands in for the simulated plant.
            pubs, subs = pubs - {"sim_plant"}, subs - {"sim_plant"}
            return (subs <= have_s) and (pubs <= have_p) and bool(have_p) and bool(have_s)
        return pubs <= have_p and subs <= have_s

    def call(self, client, request, what: str, timeout_s: float = 3.0, attempts: int = 4):
        """An idempotent service call, repeated when no answer comes.

        A client created just before its first call can lose the response: the server may
        answer before it has matched the client's response reader.  Repeating is safe for
        queries (get_state, list/get parameters).
        """
        deadline = time.monotonic() + 30.0
        while not client.service_is_ready():
            self.check_alive()
            if time.monotonic() > deadline:
                raise SessionError(f"{what}: service not available")
            time.sleep(0.05)
        for attempt in range(attempts):
            try:
                return self.wait(client.call_async(request), timeout_s, what)
            except SessionError:
                if attempt == attempts - 1:
                    raise
        raise AssertionError("unreachable")

    def activate(self, name: str) -> None:
        """Bring lifecycle node ``name`` to ACTIVE (configure first if needed).

        Each transition is followed by a fresh get_state, so a lost transition response is
        recovered by looking at the state instead of repeating the (non-idempotent) request.
        """
        get = self.node.create_client(GetState, f"/{name}/get_state")
        change = self.node.create_client(ChangeState, f"/{name}/change_state")
        nxt = {State.PRIMARY_STATE_UNCONFIGURED: Transition.TRANSITION_CONFIGURE,
               State.PRIMARY_STATE_INACTIVE: Transition.TRANSITION_ACTIVATE}
        try:
            for _ in range(6):
                state = self.call(get, GetState.Request(), f"{name} get_state").current_state
                if state.id == State.PRIMARY_STATE_ACTIVE:
                    return
                if state.id not in nxt:
                    raise SessionError(f"{name} is in lifecycle state {state.label!r}; "
                                       "restart it")
                req = ChangeState.Request()
                req.transition.id = nxt[state.id]
                try:
                    ok = self.call(change, req, f"{name} transition {req.transition.id}",
                                   timeout_s=10.0, attempts=1)
                except SessionError:
                    continue  # no answer: look at the state again
                if not ok.success:
                    raise SessionError(f"{name} refused lifecycle transition "
                                       f"{req.transition.id} (see its log)")
            raise SessionError(f"{name} did not become active")
        finally:
            self.node.destroy_client(get)
            self.node.destroy_client(change)

    # -- steps --------------------------------------------------------------------------------
    def generate(self, spec: TrajectorySpec):
        resp = self.wait(self.gen.call_async(GenerateTrajectory.Request(spec=spec)), 30.0,
                         "trajectory_server generate_trajectory")
        if not resp.success:
            raise SessionError(f"trajectory_server: {resp.message}")
        self.say(f"trajectory: {resp.message}")
        return resp.trajectory

    def select(self, surface: str) -> None:
        resp = self.wait(self.select_srv.call_async(SelectSurface.Request(surface=surface)),
                         30.0, "select_surface")
        if not resp.success:
            raise SessionError(f"select_surface {surface}: {resp.message}")
        self.say(f"surface: {resp.message}")

    def learn(self, opts: SessionOptions, trajectory_id: str, on_report):
        """LearnTrajectory; progress comes from /nbvs/miic/iteration (reliable, depth 100).

        The action's feedback carries the same reports, but rclpy 7.1's action client was
        seen to drop the last feedback messages of a goal, so the topic is what we print.
        """
        goal = LearnTrajectory.Goal(session_id=opts.session_id, trajectory_id=trajectory_id,
                                    surface="soft", max_iterations=opts.max_iterations,
                                    target_e2_percent=opts.target_e2_percent)
        shown: set[int] = set()
        lock = threading.Lock()

        def on_iteration(msg) -> None:
            with lock:
                if not msg.run_id.startswith(f"{opts.session_id}-") or msg.iteration in shown:
                    return
                shown.add(msg.iteration)
            on_report(msg)

        sub = self.node.create_subscription(IterationReport, Topics.ITERATION, on_iteration,
                                            EVENT_QOS)
        try:
            result = self._learn(goal, opts)
            # The result can overtake the last report on the other topic: wait for it briefly,
            # then show any report still missing from the result's history.
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline and any(r.iteration not in shown
                                                      for r in result.history):
                time.sleep(0.02)
            for r in result.history:
                on_iteration(r)
            return result
        finally:
            self.node.destroy_subscription(sub)

    def _learn(self, goal, opts: SessionOptions):
        return self._action(self.learn_client, goal, opts.step_timeout_s, "miic_learner",
                            "learning")

    def _action(self, client, goal, timeout_s: float, node: str, step: str):
        """Send ``goal``, wait for its result (with liveness checks), fail with a clear line."""
        gh = self.wait(client.send_goal_async(goal), 30.0, f"{node} goal")
        if not gh.accepted:
            raise SessionError(f"{node} refused the {step} goal (is it active?)")
        self._inflight = gh
        res = self.wait(gh.get_result_async(), timeout_s, f"{node} {step}")
        self._inflight = None
        if not res.result.success:
            raise SessionError(f"{node}: {res.result.message}")
        self.say(f"{step}: {res.result.message}")
        return res.result

    def execute(self, run_id: str, surface: str, waveform, opts: SessionOptions):
        goal = ExecuteWaveform.Goal(run_id=run_id, surface=surface, waveform=waveform,
                                    preroll_s=opts.preroll_s, ramp_s=0.1)
        return self._action(self.exec_client, goal, opts.step_timeout_s, "z_piezo_driver",
                            "hard reference")

    def estimate(self, opts: SessionOptions, soft: str, hard: str):
        req = EstimateCompliance.Request(session_id=opts.session_id, soft_run_id=soft,
                                         hard_run_id=hard, order=opts.order, method=opts.method)
        resp = self.wait(self.estimate_srv.call_async(req), 120.0, "compliance_estimator")
        if not resp.success:
            raise SessionError(f"compliance_estimator: {resp.message}")
        self.say(f"estimate: {resp.message}")
        return resp

    def run(self, opts: SessionOptions, on_report) -> dict:
        """The whole session; returns the JSON-ready summary.

        On any failure (a dead node, a timeout, Ctrl-C) the goal in flight is cancelled (the
        driver ramps down) and an open bag gets an ``end`` event carrying the error.
        """
        t0 = time.monotonic()
        bag = ""
        try:
            self.wait_ready()
            for name in LIFECYCLE_NODES:
                self.activate(name)
            self.wait_streams()
            bag = self.start_recording(opts.session_id, {
                "max_iterations": opts.max_iterations,
                "target_e2_percent": opts.target_e2_percent, "order": opts.order,
                "method": opts.method, "preroll_s": opts.preroll_s})
            self.publish_rig_parameters(opts.session_id, opts.spec.cutoff_hz)
            traj = self.generate(opts.spec)
            self.select("soft")
            learned = self.learn(opts, traj.waveform_id, on_report)
            self.select("hard")
            hard_id = f"{opts.session_id}-replay-hard"
            self.execute(hard_id, "hard", learned.learned_input, opts)
            est = self.estimate(opts, learned.best_run_id, hard_id)
        except BaseException as exc:
            self._abandon(opts.session_id, bag, exc)
            raise
        result = summary(opts, learned, est, hard_id, time.monotonic() - t0)
        result["bag"] = bag
        if bag:
            st = self.stop_recording(opts.session_id, result)
            result["bag_messages"] = st.get("messages", 0)
        return result

    def _abandon(self, session_id: str, bag: str, exc: BaseException) -> None:
        """Best effort after a failure: cancel the goal in flight, close the bag."""
        gh, self._inflight = self._inflight, None
        if gh is not None:  # fire and forget: the action server may be the node that died
            try:
                gh.cancel_goal_async()
            except Exception:  # noqa: BLE001 - the session is failing already
                pass
        if bag:
            try:
                self.event("end", session_id, summary={"error": str(exc) or type(exc).__name__})
            except Exception:  # noqa: BLE001
                pass

def _prony_dict(p) -> dict:
    return {"J0": p.j0_per_pa, "J": list(p.j_per_pa), "tau": list(p.tau_s),
            "J0_stderr": p.j0_stderr_per_pa, "J_stderr": list(p.j_stderr_per_pa),
            "tau_stderr": list(p.tau_stderr_s)}


def summary(opts: SessionOptions, learned, est, hard_id: str, wall_s: float) -> dict:
    its = [{"iteration": r.iteration, "e2_percent": r.e2_percent,
            "einf_percent": r.einf_percent, "e2_ac_percent": r.e2_ac_percent,
            "einf_ac_percent": r.einf_ac_percent, "run_id": r.run_id,
            "guarded_bins": r.guarded_noise_bins + r.guarded_clipped_bins}
           for r in learned.history]
    p = est.prony
    return {
        "session_id": opts.session_id,
        "miic": {"iterations": its, "best_run_id": learned.best_run_id},
        "hard_run_id": hard_id,
        "order": p.order,
        "requested_order": opts.order,
        "method": p.method,
        "prony": _prony_dict(p),
        "paper": _prony_dict(est.prony_paper) if est.prony_paper.order else None,
        "instantaneous_modulus_Pa": p.instantaneous_modulus_pa,
        "relaxed_modulus_Pa": p.relaxed_modulus_pa,
        "spectrum": {"n_points": len(est.spectrum.frequency_hz),
                     "n_spikes": int(sum(est.spectrum.spike))},
        "wall_time_s": wall_s,
    }


def format_tables(result: dict) -> str:
    """Table I (errors per iteration) and Table II (Prony parameters) as text."""
    its = result["miic"]["iterations"]
    lines = ["", "TABLE I  Tracking performance of MIIC (whole signal; AC part in brackets)",
             "Iter. No. " + "".join(f"{r['iteration']:>16d}" for r in its),
             "Einf (%)  " + "".join(f"{r['einf_percent']:>8.2f} ({r['einf_ac_percent']:5.2f})"
                                    for r in its),
             "E2 (%)    " + "".join(f"{r['e2_percent']:>8.2f} ({r['e2_ac_percent']:5.2f})"
                                    for r in its), ""]
    p, q = result["prony"], result.get("paper")
    lines += [f"TABLE II  Prony series, order {result['order']} "
              f"(joint fit +- standard error; paper method: real/imag averaged)",
              f"{'Param.':<12}{'joint fit':>12}{'stderr':>11}{'paper avg':>12}"]
    rows = [("J0 (1/Pa)", p["J0"], p["J0_stderr"], q["J0"] if q else None)]
    for i in range(len(p["J"])):
        rows.append((f"J{i + 1} (1/Pa)", p["J"][i], p["J_stderr"][i] if p["J_stderr"] else 0,
                     q["J"][i] if q and i < len(q["J"]) else None))
    for i in range(len(p["tau"])):
        rows.append((f"tau{i + 1} (s)", p["tau"][i], p["tau_stderr"][i] if p["tau_stderr"]
                     else 0, q["tau"][i] if q and i < len(q["tau"]) else None))
    for name, v, e, a in rows:
        lines.append(f"{name:<12}{v:>12.4g}{e:>11.2g}{'' if a is None else f'{a:.4g}':>12}")
    lines += ["", f"instantaneous modulus 1/J(0):   {result['instantaneous_modulus_Pa'] / 1e6:.4f} "
              "MPa", f"relaxed modulus 1/J(inf):       {result['relaxed_modulus_Pa'] / 1e6:.4f} "
              "MPa"]
    return "\n".join(lines)
