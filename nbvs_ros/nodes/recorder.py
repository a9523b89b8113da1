"""recorder: every /nbvs topic, serialized, into one rosbag2 MCAP bag per session.

Subscribes with ``raw=True`` (no deserialization in the hot path) to the graph's known
topics at start-up and to any other ``/nbvs/...`` topic it discovers later, each with the
durability its publishers offer.  A session opens with a ``start`` event on ``/nbvs/session``
(std_msgs/String, JSON) and closes with ``end``: the bag is ``<bag_root>/<session_id>/``
(:class:`nbvs_ros.bag.BagWriter`; metadata.yaml from the first chunk on, crash-safe to the
last chunk).  ``/nbvs/recorder/status`` (latched JSON) says which bag is open and, after
``end``, how many messages it holds.
"""

from __future__ import annotations

import json
import re
import threading
import time
from pathlib import Path

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String

from ..bag import BagError, BagWriter, signal_block_info
from ..bag.cdr import message_class
from ..graph import BLOCK_TOPICS, EVENT_QOS, LATCHED_QOS, TOPIC_TYPES, Topics
from ..ids import InvalidIdError, check_session_id
from .params import Param, ParameterError, declare
from .runner import run_node

PARAMS = (
    Param("bag_root", "bags", "directory that receives one bag directory per session"),
    Param("topic_regex", r"^/nbvs/", "topics to record (Python regex on the full name)"),
    Param(
        "chunk_size_bytes",
        2 * 1024 * 1024,
        "MCAP chunk size: a crash loses at most one",
        "B",
        4096,
        1 << 30,
    ),
    Param("discovery_period_s", 1.0, "how often to look for new topics", "s", 0.05, 60.0),
    Param(
        "flush_period_s",
        0.1,
        "close an open chunk after this long without new data",
        "s",
        0.05,
        60.0,
    ),
    Param(
        "drain_s",
        10.0,
        "after a session's end event, keep recording queued blocks up to this long",
        "s",
        0.0,
        600.0,
    ),
)
QUIET_S = 0.3  # after 'end', every run complete and the topics silent this long: close
STATUS = Topics.RECORDER_STATUS


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.p = declare(self, PARAMS)
        try:
            self.topic_re = re.compile(self.p["topic_regex"])
        except re.error as exc:
            raise ParameterError(
                f"parameter recorder.topic_regex = {self.p['topic_regex']!r} "
                f"is not a valid regex ({exc})"
            ) from None
        self.root = Path(self.p["bag_root"]).resolve()
        self.lock = threading.Lock()
        self.writer: BagWriter | None = None
        self.session_id = ""
        self.subs: dict[str, object] = {}
        self.closing: tuple[dict, float] | None = None
        self.last_data_t = 0.0
        # (topic, run id) of block streams begun but without their last block yet / finished:
        # after the session's end event the bag closes only when nothing is open.
        self.open_runs: set[tuple[str, str]] = set()
        self.closed_runs: set[tuple[str, str]] = set()
        self.types: dict[str, str] = {}
        self.qos: dict[str, QoSProfile] = {}
        self.group = MutuallyExclusiveCallbackGroup()
        self.pub_status = self.create_publisher(String, STATUS, LATCHED_QOS.profile())
        for topic, (type_name, qos) in TOPIC_TYPES.items():
            if topic != Topics.SESSION:
                self.subscribe(topic, type_name, qos.profile())
        # Session events open/close bags; they are written into the bag by on_session.
        self.types[Topics.SESSION], self.qos[Topics.SESSION] = (
            "std_msgs/msg/String",
            EVENT_QOS.profile(),
        )
        self.create_subscription(
            String, Topics.SESSION, self.on_session, EVENT_QOS.profile(), callback_group=self.group
        )
        self.create_timer(self.p["discovery_period_s"], self.discover)
        self.create_timer(self.p["flush_period_s"], self.flush)
        self.publish_status("idle")
        self.get_logger().info(f"recording /nbvs topics into {self.root}/<session_id>/")

    def subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        if topic in self.subs or topic in (STATUS, Topics.SESSION):
            return
        cls = message_class(type_name)
        self.types[topic], self.qos[topic] = type_name, qos
        self.subs[topic] = self.create_subscription(
            cls,
            topic,
            lambda data, t=topic: self.on_message(t, data),
            qos,
            raw=True,
            callback_group=self.group,
        )
        with self.lock:
            if self.writer is not None:
                self.writer.add_topic(topic, type_name, [qos])

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if (
                topic in self.subs
                or topic in (STATUS, Topics.SESSION)
                or not self.topic_re.search(topic)
            ):
                continue
            offered = self.get_publishers_info_by_topic(topic)
            transient = any(
                i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in offered
            )
            qos = QoSProfile(
                depth=1000,
                reliability=LATCHED_QOS.profile().reliability,
                durability=DurabilityPolicy.TRANSIENT_LOCAL
                if transient
                else DurabilityPolicy.VOLATILE,
            )
            try:
                self.subscribe(topic, types[0], qos)
                self.get_logger().info(f"recording {topic} ({types[0]})")
            except (BagError, ValueError):
                self.get_logger().warning(f"cannot record {topic}: type {types[0]} unknown")

    # -- hot path ---------------------------------------------------------------------------
    def on_message(self, topic: str, data: bytes) -> None:
        with self.lock:
            if self.writer is None:
                return
            self.writer.write(topic, data, time.time_ns())
            self.last_data_t = time.monotonic()
            if topic in BLOCK_TOPICS:
                # Cheap CDR header parse (no data copy): which runs are still open per topic.
                info = signal_block_info(data)
                key = (topic, info.run_id)
                if info.last:
                    self.open_runs.discard(key)
                elif info.block_index == 0 or key not in self.closed_runs:
                    self.open_runs.add(key)
                if info.last:
                    self.closed_runs.add(key)

    def flush(self) -> None:
        with self.lock:
            if self.writer is not None:
                self.writer.maybe_flush()
        if self.closing is not None:
            event, deadline = self.closing
            now = time.monotonic()
            with self.lock:
                pending = sorted(self.open_runs)
            if (not pending and now - self.last_data_t > QUIET_S) or now > deadline:
                if pending:
                    self.get_logger().error(
                        f"session {self.session_id}: closing after {self.p['drain_s']:g} s "
                        f"with {len(pending)} runs still missing their last block, e.g. "
                        f"{pending[0][1]} on {pending[0][0]}"
                    )
                    with self.lock:
                        if self.writer is not None:
                            self.writer.set_custom_data(
                                "incomplete_runs", ",".join(f"{t}:{r}" for t, r in pending)
                            )
                self.closing = None
                self.close(event)

    # -- sessions ---------------------------------------------------------------------------
    def on_session(self, msg: String) -> None:
        try:
            event = json.loads(msg.data)
        except json.JSONDecodeError:
            self.get_logger().warning(f"ignoring a non-JSON session event: {msg.data[:80]!r}")
            return
        if not isinstance(event, dict):
            self.get_logger().warning(
                f"ignoring a session event that is not an object: {msg.data[:80]!r}"
            )
            return
        kind, sid = event.get("event"), str(event.get("session_id", ""))
        if kind == "start" and sid == self.session_id and self.writer is not None:
            return  # a repeated start of the session being recorded
        if kind == "start" and sid and not self.open(sid):
            return  # refused: neither opened nor written into the bag being recorded
        self.on_message(Topics.SESSION, _serialized_string(msg.data))
        if kind == "end" and sid == self.session_id:
            # Blocks travel on other topics and may still be queued (or being repaired by
            # DDS) behind this event: close once every run begun has its last block on every
            # block topic (at most drain_s).
            self.closing = (event, time.monotonic() + self.p["drain_s"])

    def open(self, session_id: str) -> bool:
        try:  # the id becomes a directory name: it must stay one path component
            check_session_id(session_id)
        except InvalidIdError as exc:
            self.get_logger().error(f"refusing to open a bag: {exc}")
            self.publish_status("error", error=str(exc), session_id=session_id)
            return False
        self.closing = None
        self.close({"event": "superseded"})
        bag_dir = self.root / session_id
        try:
            writer = BagWriter(bag_dir, chunk_size_bytes=self.p["chunk_size_bytes"])
        except BagError as exc:
            self.get_logger().error(f"cannot open bag for session {session_id}: {exc}")
            self.publish_status("error", error=str(exc), session_id=session_id)
            return False
        writer.set_custom_data("session_id", session_id)
        writer.set_custom_data("software_versions", json.dumps(software_versions()))
        for topic, type_name in self.types.items():
            writer.add_topic(topic, type_name, [self.qos[topic]])
        with self.lock:
            self.writer, self.session_id, self.bag_dir = writer, session_id, bag_dir
            self.open_runs, self.closed_runs = set(), set()
        self.get_logger().info(f"session {session_id}: recording to {bag_dir}")
        self.publish_status("recording", session_id=session_id)
        return True

    def close(self, event: dict) -> None:
        with self.lock:
            writer, self.writer = self.writer, None
        if writer is None:
            return
        writer.set_custom_data("session_end", event.get("event", ""))
        counts = writer.counts
        writer.close()
        total = sum(counts.values())
        self.get_logger().info(f"session {self.session_id}: bag closed, {total} messages")
        self.publish_status("closed", session_id=self.session_id, messages=total, counts=counts)

    def publish_status(self, state: str, **extra) -> None:
        info = {"state": state, "bag": str(getattr(self, "bag_dir", "")), **extra}
        self.pub_status.publish(String(data=json.dumps(info)))

    def before_shutdown(self) -> None:
        self.close({"event": "shutdown"})


def software_versions() -> dict[str, str]:
    import importlib.metadata as md
    import platform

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
    from ..bag import serialize

    return serialize(String(data=text))


def main() -> int:
    return run_node(Recorder, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
