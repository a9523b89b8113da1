"""Whether a session step is using the rig: the learner's or the driver's goal in progress.

A node that moves the stage or the tip (xy_stage, probe_controller) must not do so while the
driver plays a run or the learner learns: the tip is in contact then.  :class:`BusyWatcher`
subscribes to those actions' goal status topics and says which of them have a goal in
progress.  A server that died mid-goal leaves its last, latched status behind ("executing",
forever): an action whose status topic has no publisher any more is not busy (else a dead
learner would keep the tip from being withdrawn).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

from action_msgs.msg import GoalStatus, GoalStatusArray
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node

from ..graph import ACTION_STATUS_QOS, Topics
from ..waiting import wait_until

#: Goal states in which a session step holds the rig (the tip may be in contact).
ACTIVE = (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING, GoalStatus.STATUS_CANCELING)
#: The actions whose goals hold the rig.
SESSION_ACTIONS = (Topics.EXECUTE, Topics.LEARN)


class BusyWatcher:
    """The session actions with a goal in progress, from their status topics.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that subscribes (and whose graph view counts the status publishers).
    actions : sequence of str, optional
        Action names to watch; default the driver's and the learner's.
    callback_group : rclpy.callback_groups.CallbackGroup, optional
        Group of the status subscriptions.
    """

    def __init__(
        self,
        node: Node,
        actions: Sequence[str] = SESSION_ACTIONS,
        callback_group: CallbackGroup | None = None,
    ) -> None:
        self.node = node
        self.active: dict[str, bool] = {}
        for action in actions:
            node.create_subscription(
                GoalStatusArray,
                f"{action}/_action/status",
                functools.partial(self.on_status, action),
                ACTION_STATUS_QOS.profile(),
                callback_group=callback_group,
            )

    def on_status(self, action: str, msg: GoalStatusArray) -> None:
        self.active[action] = any(s.status in ACTIVE for s in msg.status_list)

    def busy(self) -> list[str]:
        """The watched actions (full names) with a goal in progress on a live server."""
        return [
            a
            for a, on in self.active.items()
            if on and self.node.count_publishers(f"{a}/_action/status") > 0
        ]

    def short_names(self) -> list[str]:
        """:meth:`busy` as the actions' last name components (``learn``, ``execute``)."""
        return [a.rsplit("/", 1)[-1] for a in self.busy()]

    def wait_idle(self, grace_s: float) -> bool:
        """Wait up to ``grace_s`` (s) for no action to be busy; whether none is.

        A goal's final status travels apart from its result: a session that just got the
        learner's result may ask before the status says the goal is done.
        """
        try:
            wait_until(lambda: not self.busy(), grace_s, "", poll_s=0.02)
        except TimeoutError:
            return False
        return True
