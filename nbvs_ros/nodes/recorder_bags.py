"""What the recorder records and where: its parameters, the bag of a session and what that
bag must hold, the helpers of :mod:`nbvs_ros.nodes.recorder` that need no node."""

from __future__ import annotations

import importlib.metadata as md
import platform

from rclpy.qos import QoSProfile
from std_msgs.msg import String

from ..bag import serialize
from ..graph import Topics
from ..ids import InvalidIdError, check_session_id
from .defaults import RecorderDefaults
from .params import Param

_RD = RecorderDefaults()
PARAMS = (
    Param(
        "client_timeout_s",
        _RD.client_timeout_s,
        "close the bag (session_end client_lost) when the session's client has been gone "
        "from the graph this long",
        "s",
        0.5,
        3600.0,
    ),
    Param(
        "bag_root",
        _RD.bag_root,
        "directory that receives one bag directory per session",
        read_only=True,
    ),
    Param(
        "topic_regex",
        _RD.topic_regex,
        "topics to record (Python regex on the full name)",
        read_only=True,
    ),
    Param(
        "chunk_size_bytes",
        _RD.chunk_size_bytes,
        "MCAP chunk size: a crash loses at most one",
        "B",
        4096,
        1 << 30,
    ),
    Param(
        "discovery_period_s",
        _RD.discovery_period_s,
        "how often to look for new topics",
        "s",
        0.05,
        60.0,
        read_only=True,
    ),
    Param(
        "flush_period_s",
        _RD.flush_period_s,
        "close an open chunk after this long without new data",
        "s",
        0.05,
        60.0,
        read_only=True,
    ),
    Param(
        "drain_s",
        _RD.drain_s,
        "after a session's end event, keep recording queued blocks up to this long",
        "s",
        0.0,
        600.0,
    ),
)
QUIET_S = 0.3  # after 'end', every run complete and the topics silent this long: close
STATUS = Topics.RECORDER_STATUS
#: Latched outputs a finished session must have in its bag.
EXPECTED_LATCHED = (
    Topics.TRAJECTORY,
    Topics.RIG,
    Topics.LEARNED_INPUT,
    Topics.SPECTRUM,
    Topics.PRONY,
)
#: Block topics whose runs are on that topic only (a calibration's thermal noise record).
SOLO_BLOCK_TOPICS = (Topics.CAL_THERMAL,)


def bag_parts(session_id: str, group: object) -> tuple[str, ...]:
    """The bag's directory below ``bag_root``: ``(session_id,)``, or, for a session of a
    group (a start event's ``options.bag_group``, e.g. a map id), ``(group, member)`` where
    the session id is ``<group>.<member>``: a map's point ``m1.p004`` is recorded in
    ``<bag_root>/m1/p004/``.  Both parts are safe ids (InvalidIdError, one line, otherwise):
    never a path."""
    if group in ("", None):
        return (session_id,)
    check_session_id(group, "options.bag_group")
    assert isinstance(group, str)
    prefix = group + "."
    if not session_id.startswith(prefix):
        raise InvalidIdError(
            f"session id {session_id!r} of bag group {group!r} must be '{group}.<name>'; "
            "name the session after its group"
        )
    return (group, check_session_id(session_id[len(prefix) :], "session id's member name"))


def expected_latched(options: object) -> tuple[str, ...]:
    """The latched outputs a session's bag must hold, from its start event's options: a
    calibration-only session (``nbvs calibrate``) has no trajectory or estimate, and one
    that calibrates has the calibration result too."""
    opts = options if isinstance(options, dict) else {}
    if opts.get("calibrate_only") is True:
        return (Topics.RIG, Topics.CAL_RESULT)
    if opts.get("calibrate") is True:
        return (*EXPECTED_LATCHED, Topics.CAL_RESULT)
    return EXPECTED_LATCHED


#: Latched descriptions of the graph that hold for every session and are published once, at
#: a node's start-up (before any bag is open): the last one seen is written into every bag
#: when it opens.  Other latched topics are not carried over: an earlier session's
#: trajectory or Prony fit must not appear in the next session's bag.
CARRIED_LATCHED = (Topics.RIG_INFO,)
#: The recorder's readers keep at least this many messages per topic: a latched topic
#: published twice before the executor takes the first (depth 1) would lose that one.
MIN_READER_DEPTH = 100


def _short_text(value: object, limit: int = 256) -> str:
    """A string field of an event, or '' when it is anything else (or absurdly long)."""
    return value if isinstance(value, str) and len(value) < limit else ""


def _expectations(event: dict) -> tuple[dict | None, bool]:
    """(summary, expect latched outputs) of a closing event: only a session that finished
    (an 'end' with a summary and no error) must have all its runs and latched outputs."""
    summary = event.get("summary")
    if event.get("event") == "end" and isinstance(summary, dict) and "error" not in summary:
        return summary, True
    return None, False


def _deep(qos: QoSProfile) -> QoSProfile:
    """``qos`` with a reader history of at least MIN_READER_DEPTH (durability kept)."""
    if qos.depth >= MIN_READER_DEPTH:
        return qos
    return QoSProfile(
        depth=MIN_READER_DEPTH,
        history=qos.history,
        reliability=qos.reliability,
        durability=qos.durability,
    )


def _why(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.strerror}: {exc.filename}" if exc.filename else exc.strerror
    return str(exc)


def software_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in (
        "nbvs_ros",
        "ros-rclpy",
        "ros-rmw-fastrtps-cpp",
        "numpy",
        "scipy",
        "numba",
        "mcap",
        "rosbags",
        "matplotlib",
    ):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            pass
    return out


def _serialized_string(text: str) -> bytes:
    return serialize(String(data=text))
