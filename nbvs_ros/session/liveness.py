"""Who died: the liveness checks a session polls, and the launcher's death announcements.

* :func:`process_watch`: the graph's processes are ours (``nbvs demo``, ``nbvs map``): the
  first one that exited is named, with its last output.
* :func:`graph_watch`: the graph is someone else's (``nbvs measure``): a ``node_died`` event
  latched by ``nbvs launch`` names the node at once; without one, the node is told from the
  survivors by how long each stays listed in the graph.
* :class:`DeathAnnouncer`: ``nbvs launch``'s side of that event.

A check raises :class:`~nbvs_ros.session.NodeDied` naming the node(s).
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from typing import Any, Protocol

from rcl_interfaces.srv import ListParameters
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String

from ..graph import LATCHED_QOS, REQUIRED_NODES, Topics
from ..waiting import WaitTimeout, wait_until
from .host import spun_node
from .options import GONE_AFTER_S, NodeDied

#: Several listed nodes not answering: how long (s) to wait for the ones merely shutting
#: down to leave, so the one left listed is the one that died.  Longer than a DDS lease
#: (~20 s): if even the dead node's entry expires meanwhile, it is the last one to leave.
SETTLE_S = 25.0


class _Child(Protocol):
    name: str
    lines: list[str]

    @property
    def returncode(self) -> int | None: ...


class _Group(Protocol):
    def first_dead(self) -> _Child | None: ...


def process_watch(group: _Group) -> Callable[[], None]:
    """Liveness check of a graph whose processes we started (a ProcessGroup)."""

    def check() -> None:
        dead = group.first_dead()
        if dead is not None:
            tail = "; ".join(dead.lines[-3:])
            raise NodeDied(
                f"node {dead.name} died (exit status {dead.returncode})"
                + (f"; its last output: {tail}" if tail else ""),
                (dead.name,),
            )

    return check


def graph_watch(holder: dict[str, Any], gone_after_s: float = GONE_AFTER_S) -> Callable[[], None]:
    """Liveness check for ``measure``: name the required node that stopped.

    ``holder['node']`` is the session's node (see :func:`~nbvs_ros.session.host.run_session`);
    until it is there the check passes.  ``nbvs launch`` latches a ``node_died`` event on
    /nbvs/graph/events before it stops the rest of the graph: when one arrives, that node is
    named.  Without it (another launcher): a node that exits cleanly leaves the graph at
    once; a killed one stays listed until its DDS lease expires (~20 s).  ``nbvs launch``
    stops the whole graph when one node dies, so the survivors leave first and the dead node
    is the one still listed: when required nodes have been missing for ``gone_after_s`` (s),
    the ones still listed are probed (their parameter service); of those that do not answer,
    the ones that leave the graph within ``SETTLE_S`` were only shutting down, and the one
    that stays is named as the node that died.
    """
    seen: set[str] = set()
    missing_since: dict[str, float] = {}
    deaths: list[dict] = []

    def on_event(msg: String) -> None:
        try:
            event = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(event, dict) and event.get("event") == "node_died":
            deaths.append(event)

    def check() -> None:
        node: Node | None = holder.get("node")
        if node is None:
            return
        subscribed = holder.get("events_node") is node
        if not subscribed:  # to the launcher's announcements (if any)
            node.create_subscription(String, Topics.GRAPH_EVENTS, on_event, LATCHED_QOS.profile())
            holder["events_node"] = node
        if deaths:
            d = deaths[0]
            name = str(d.get("node", "?"))
            raise NodeDied(
                f"node {name} died (exit status {d.get('exit_status')}, reported by nbvs "
                "launch, which stopped the rest of the graph)",
                (name,),
            )
        names = set(node.get_node_names())
        now = time.monotonic()
        gone = []
        for name in REQUIRED_NODES:
            if name in names:
                seen.add(name)
                missing_since.pop(name, None)
            elif name in seen:
                since = missing_since.setdefault(name, now)
                if now - since > gone_after_s:
                    gone.append(name)
        if not gone:
            return
        dead = _last_listed(node, [n for n in REQUIRED_NODES if n in seen and n in names])
        if dead:
            raise NodeDied(
                f"node {', '.join(dead)} died (still listed in the graph but no longer "
                f"answering); the rest of the graph stopped after it",
                tuple(dead),
            )
        raise NodeDied(f"node {', '.join(gone)} left the graph (crashed or stopped)", tuple(gone))

    return check


def _last_listed(node: Node, listed: list[str]) -> list[str]:
    """Of the ``listed`` nodes, those that do not answer and stay listed longest.

    A clean exit leaves the graph at once, a killed node only when its lease expires: the
    candidates that leave first (within ``SETTLE_S``) were shutting down.
    """
    dead = unanswering(node, listed)
    deadline = time.monotonic() + SETTLE_S
    while len(dead) > 1 and time.monotonic() < deadline:
        time.sleep(0.2)
        now_listed = set(node.get_node_names())
        still = [n for n in dead if n in now_listed]
        if not still:
            break  # the last ones left within one poll: they cannot be told apart
        dead = still
    return dead


def unanswering(
    node: Node, names: Sequence[str], attempts: int = 3, timeout_s: float = 0.7
) -> list[str]:
    """Those of ``names`` that do not answer their list_parameters service (probed at once).

    Each of ``attempts`` rounds waits up to ``timeout_s`` (s) for the ones still pending.
    """
    clients = {n: node.create_client(ListParameters, f"/{n}/list_parameters") for n in names}
    pending = list(names)
    try:
        for _ in range(attempts):  # a just-created client can lose its first response
            if not pending:
                break
            futures = {n: clients[n].call_async(ListParameters.Request()) for n in pending}
            try:
                wait_until(functools.partial(_all_done, futures), timeout_s, "", poll_s=0.05)
            except WaitTimeout:
                pass
            pending = [n for n in pending if not futures[n].done()]
        return pending
    finally:
        for c in clients.values():
            node.destroy_client(c)


def _all_done(futures: dict[str, Any]) -> bool:
    return all(f.done() for f in futures.values())


class DeathAnnouncer:
    """The launcher's voice on the graph: latches ``node_died`` on /nbvs/graph/events.

    A client (``nbvs measure``, :func:`graph_watch`) then names the node that died at once
    instead of telling it from the survivors the launcher stops by how long each stays
    listed.  Construction raises when rclpy cannot start here (the launcher then supervises
    without announcing); :meth:`announce` is best effort.
    """

    #: How long the announcement may hold up stopping the survivors (s).
    ACK_S = 1.0

    def __init__(self, domain_id: int) -> None:
        self._host = ExitStack()
        try:
            node = self._host.enter_context(spun_node(domain_id, "nbvs_launch", threads=1))
            self.pub: Any = node.create_publisher(
                String, Topics.GRAPH_EVENTS, LATCHED_QOS.profile()
            )
        except BaseException:
            self.close()
            raise

    def announce(self, name: str, exit_status: int) -> None:
        """Latch that node ``name`` exited with ``exit_status``; wait up to ``ACK_S``."""
        if self.pub is None:
            return
        event = {"event": "node_died", "node": name, "exit_status": exit_status}
        try:
            self.pub.publish(String(data=json.dumps(event)))
            self.pub.wait_for_all_acked(Duration(seconds=self.ACK_S))
        except Exception:  # noqa: BLE001 - best effort, see the class docstring
            pass

    def close(self) -> None:
        """Destroy the node and shut its context down (idempotent)."""
        self.pub = None
        self._host.close()
