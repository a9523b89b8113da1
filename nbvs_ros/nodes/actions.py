"""An ActionClient without the request/response race of rclpy 7.1.

rclpy's ActionClient sends a goal, cancel or result request and only *then* stores the
future under the request's sequence number.  On a MultiThreadedExecutor another thread can
take the response in between; rclpy then logs "Ignoring unexpected goal response" and the
future never completes (seen here: a driver goal unanswered for 10 s mid-session).  The
service Client guards the same sequence with a lock; this subclass does so for actions: the
requests and the processing of responses take one lock.

``RESULT_TIMEOUT_S`` bounds how long the project's action servers keep a finished goal.
"""

from __future__ import annotations

import threading

from rclpy.action import ActionClient

#: How long (s) an action server keeps a finished goal - its request and its result.
#: rclpy's default is 900 s: the driver's goals carry whole waveforms (~2.9 MB per run) and
#: the learner's results the learned input, so memory grew with every run of the last 15
#: minutes.  Clients ask for the result as soon as the goal is accepted.
RESULT_TIMEOUT_S = 30


class SafeActionClient(ActionClient):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._request_lock = threading.RLock()

    def send_goal_async(self, *args, **kwargs):
        with self._request_lock:
            return super().send_goal_async(*args, **kwargs)

    def _cancel_goal_async(self, goal_handle):
        with self._request_lock:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._request_lock:
            return super()._get_result_async(goal_handle)

    async def execute(self, taken_data):
        # The parent's coroutine never really suspends (its awaits run callbacks inline), so
        # holding a thread lock across it is safe and keeps registration and dispatch apart.
        with self._request_lock:
            await super().execute(taken_data)
