"""The session's side of recording: start/end events, recorder status, rig parameters."""

from __future__ import annotations

import json
import secrets
import threading

from nbvs_msgs.msg import RigParameters
from std_msgs.msg import String

from ..graph import EVENT_QOS, LATCHED_QOS, LAUNCHED_NODES, QosSpec, Topics
from ..waiting import wait_until
from .graph_client import GraphClient
from .options import SessionError


class NoRecorderAnswer(SessionError):
    """The recorder sent no status for this session in time (the start may be repeated)."""


#: How long a session waits for the recorder to be discovered and to subscribe its events.
RECORDER_WAIT_S = 15.0
#: The recorder's status is latched (depth 1 on its side); our reader keeps a few, so a status
#: for another session arriving right after ours does not replace ours before it is taken.
STATUS_QOS = QosSpec(depth=20, transient_local=True)


class RecorderLink:
    """Opens and closes the session's bag through the recorder node's events and status."""

    def __init__(self, graph: GraphClient) -> None:
        self.graph = graph
        node = graph.node
        self.pub_session = node.create_publisher(String, Topics.SESSION, EVENT_QOS.profile())
        self.pub_rig = node.create_publisher(RigParameters, Topics.RIG, LATCHED_QOS.profile())
        self.recorder_status: dict = {}
        self._by_session: dict[str, dict] = {}  # last status per session id
        self._nonce: dict[str, str] = {}  # session id -> nonce of our start event
        self._status_cond = threading.Condition()
        node.create_subscription(
            String, Topics.RECORDER_STATUS, self._on_status, STATUS_QOS.profile()
        )

    def _on_status(self, msg) -> None:
        try:
            status = json.loads(msg.data)
        except ValueError:
            return  # not the recorder's (a status is JSON): never let it stop our executor
        if not isinstance(status, dict):
            return
        with self._status_cond:
            self.recorder_status = status
            # Kept per session: another session's status right after ours must not hide it.
            self._by_session[str(status.get("session_id", ""))] = status
            self._status_cond.notify_all()

    def _wait_status(
        self, session_id: str, state: str, timeout_s: float, live: bool = True
    ) -> dict:
        """The recorder's ``state`` status for our start of ``session_id``.

        Only statuses that echo our start's nonce count: the status topic is latched, and an
        earlier run with the same id (refused, or recorded) must not answer for this one.
        """
        nonce = self._nonce.get(session_id)

        def reported() -> dict | None:
            st = self._by_session.get(session_id, {})
            if nonce is not None and st.get("nonce") != nonce:
                return None
            if st.get("state") not in (state, "error"):
                return None
            if st["state"] == "error":
                raise SessionError(f"recorder: {st.get('error')}")
            return st

        return wait_until(
            reported,
            timeout_s,
            f"recorder did not report {state!r} for session {session_id} within {timeout_s:g} s",
            error=NoRecorderAnswer,
            check=self.graph.check_alive if live else None,
            cond=self._status_cond,
            poll_s=0.2,
        )

    def start(self, session_id: str, options: dict, required: bool = True) -> str:
        """Open the session's bag; returns the bag path ('' when ``required`` is False).

        A recorder is waited for (discovery can hide a running node from one look at the
        graph); none within RECORDER_WAIT_S fails the session.  The recorder refuses (status
        ``error``) a second session while a bag is open: that fails at once, naming it.
        """
        if not required:
            self.graph.say("recording off (--no-record): this session is not recorded")
            return ""
        wait_until(
            lambda: self.graph.has_recorder() and self.pub_session.get_subscription_count() > 0,
            RECORDER_WAIT_S,
            f"no recorder in the graph after {RECORDER_WAIT_S:g} s (node 'recorder' subscribing "
            f"{Topics.SESSION}): start it (`nbvs launch` does), or run `nbvs measure "
            "--no-record` to measure without a bag",
            error=SessionError,
            check=self.graph.check_alive,
            poll_s=0.05,
        )
        # The event is volatile and the recorder's match may lag ours: repeat it until the
        # recorder answers (it ignores a start for the session it is already recording).
        st = {}
        self._nonce[session_id] = nonce = secrets.token_hex(8)
        for _ in range(15):
            self.event(
                "start",
                session_id,
                options=options,
                client=self.graph.node.get_fully_qualified_name(),
                nonce=nonce,
            )
            try:  # a refusal or a dead node (check_alive) ends the session; silence repeats
                st = self._wait_status(session_id, "recording", 1.0)
                break
            except NoRecorderAnswer:
                continue
        if not st:
            raise SessionError(f"recorder did not open a bag for session {session_id} within 15 s")
        self.graph.say(f"recording to {st['bag']}")
        return st["bag"]

    def stop(self, session_id: str, summary: dict) -> dict:
        self.event("end", session_id, summary=summary)
        st = self._wait_status(session_id, "closed", 30.0)
        missing = st.get("incomplete") or []
        if missing:
            self.graph.say(
                f"warning: the bag misses data ({len(missing)} items; `nbvs bag info "
                f"{st.get('bag', '')}` lists them), e.g. {missing[0]}"
            )
        return st

    def wait_closed(self, session_id: str, timeout_s: float) -> dict:
        """After a failure: the bag's ``closed`` status, without liveness checks (a node is
        known dead); raises on timeout or an error status."""
        return self._wait_status(session_id, "closed", timeout_s, live=False)

    def event(self, kind: str, session_id: str, **data) -> None:
        """Publish a session event; events of a session we started carry its nonce."""
        if session_id in self._nonce:
            data.setdefault("nonce", self._nonce[session_id])
        self.pub_session.publish(
            String(data=json.dumps({"event": kind, "session_id": session_id, **data}))
        )

    def publish_rig_parameters(self, session_id: str, cutoff_hz: float) -> dict:
        """Read every node's parameters and latch them (with the calibration) on /nbvs/rig."""
        params = {
            name: self.graph.node_parameters(name)
            for name in LAUNCHED_NODES
            if name in self.graph.node.get_node_names()
        }
        sensor = params.get("deflection_sensor", {})
        est = params.get("compliance_estimator", {})
        drv = params.get("z_piezo_driver", {})
        msg = RigParameters(
            session_id=session_id,
            spring_constant_n_per_m=float(sensor.get("spring_constant_n_per_m", 0.0)),
            sensitivity_m_per_v=float(sensor.get("sensitivity_m_per_v", 0.0)),
            tip_radius_m=float(est.get("tip_radius_m", 0.0)),
            poisson_ratio=float(est.get("poisson_ratio", 0.0)),
            sample_rate_hz=float(drv.get("sample_rate_hz", 0.0)),
            cutoff_hz=cutoff_hz,
            backend=str(drv.get("backend", "")),
            parameters_json=json.dumps(params),
        )
        self.pub_rig.publish(msg)
        return params
