"""The session: one NBVS measurement driven through a running graph.

``client`` (the steps), ``graph_client`` (waiting on the graph), ``recording`` (the bag's
events and the rig parameters), ``results`` (summary and tables), ``options``; ``host``
(the in-process rclpy node a session runs on), ``liveness`` (which node died).
"""

from .client import SessionClient
from .options import NodeDied, SessionError, SessionOptions, SettingsRefused
from .results import format_tables, summary

__all__ = [
    "NodeDied",
    "SessionClient",
    "SessionError",
    "SessionOptions",
    "SettingsRefused",
    "format_tables",
    "summary",
]
