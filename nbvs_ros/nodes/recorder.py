"""recorder: every /nbvs topic, serialized, into one rosbag2 MCAP bag per session.

Subscribes with ``raw=True`` (no deserialization in the hot path) to the graph's known
topics at start-up and to any other ``/nbvs/...`` topic it discovers later, each with the
durability its publishers offer.  A session opens with a ``start`` event on ``/nbvs/session``
(std_msgs/String, JSON) and closes with ``end``: the bag is ``<bag_root>/<session_id>/``
(:class:`nbvs_ros.bag.BagWriter`; a start whose ``options.bag_group`` is G and whose
session id is ``G.<name>`` goes to ``<bag_root>/G/<name>/``, see :func:`bag_parts`;
metadata.yaml from the first chunk on, crash-safe to the
last chunk).  ``/nbvs/recorder/status`` (latched JSON) says which bag is open and, after
``end``, how many messages it holds and what it misses (``incomplete``: gaps per block topic
and run, latched outputs without a message; also in the bag's ``custom_data``
``nbvs.incomplete``).

A graph runs one session at a time: a ``start`` for another session while a bag is open is
refused (status ``error`` for that session id, naming the session being recorded); the open
bag is never closed by it.  A bag that cannot be created or written (an unwritable
``bag_root``, a full disk) gives status ``error`` for the session and one log line; the node
keeps running.
"""

from __future__ import annotations

import functools
import json
import re
import threading
import time
from pathlib import Path
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String

from ..bag import BagError, BagWriter, message_definition, signal_block_info, type_hash
from ..bag.cdr import message_class
from ..bag.completeness import INCOMPLETE_KEY, Completeness
from ..graph import BLOCK_TOPICS, EVENT_QOS, LATCHED_QOS, TOPIC_TYPES, Topics
from ..ids import InvalidIdError, check_session_id
from .params import ParameterError, declare
from .recorder_bags import (
    CARRIED_LATCHED,
    EXPECTED_LATCHED,
    PARAMS,
    QUIET_S,
    SOLO_BLOCK_TOPICS,
    STATUS,
    _deep,
    _expectations,
    _serialized_string,
    _short_text,
    _why,
    bag_parts,
    expected_latched,
    software_versions,
)
from .runner import run_node


class Recorder(Node):
    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("recorder", **node_kwargs)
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
        self.nonce = ""  # of the start event of the session being recorded
        self.client = ""  # node that started the session being recorded ('' = unknown)
        self.carried: dict[str, bytes] = {}  # last message of each CARRIED_LATCHED topic
        self.client_missing_since: float | None = None
        self.next_client_check = 0.0
        self.closing: tuple[dict, float] | None = None
        self.last_data_t = 0.0
        # Per (block topic, run) continuity and per-topic counts of the open bag: after the
        # session's end event the bag closes only when every run begun has its last block.
        self.track = Completeness(BLOCK_TOPICS, EXPECTED_LATCHED, SOLO_BLOCK_TOPICS)
        self.warned: set[str] = set()  # each warning once per process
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
        message_definition(type_name), type_hash(type_name)  # BagError now, not in open()
        self.types[topic], self.qos[topic] = type_name, qos  # the bag keeps the graph's QoS
        self.subs[topic] = self.create_subscription(
            cls,
            topic,
            functools.partial(self.on_message, topic),
            _deep(qos),
            raw=True,
            callback_group=self.group,
        )
        try:
            with self.lock:
                if self.writer is not None:
                    self.writer.add_topic(topic, type_name, [qos])
        except (OSError, BagError) as exc:
            self.fail(exc)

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
            except (BagError, ValueError) as exc:
                self.warn_once(f"cannot record {topic}: {exc}")

    def warn_once(self, text: str) -> None:
        if text not in self.warned:
            self.warned.add(text)
            self.get_logger().warning(text)

    # -- hot path ---------------------------------------------------------------------------
    def on_message(self, topic: str, data: bytes) -> None:
        with self.lock:
            if topic in CARRIED_LATCHED:
                self.carried[topic] = data
            if self.writer is None:
                return
            try:
                self.writer.write(topic, data, time.time_ns())
            except (OSError, BagError) as exc:
                failed = exc
            else:
                self.last_data_t = time.monotonic()
                if topic in BLOCK_TOPICS:
                    # Cheap CDR header parse (no data copy): continuity per topic and run.
                    try:
                        self.track.block(topic, signal_block_info(data))
                    except BagError as exc:
                        self.warn_once(f"{topic}: {exc}")
                else:
                    self.track.message(topic)
                return
        self.fail(failed)

    def fail(self, exc: BaseException) -> None:
        """The open bag cannot be written: drop it, say why (log and status); keep running."""
        with self.lock:
            writer, self.writer = self.writer, None
        self.closing = None
        if writer is None:
            return
        try:
            writer.close()
        except (OSError, BagError):
            pass  # what reached the disk stays readable (`nbvs bag recover`)
        text = (
            f"cannot write bag {self.bag_dir} ({_why(exc)}); recording of session "
            f"{self.session_id} stopped: free space or set recorder.bag_root to a writable "
            "directory"
        )
        self.get_logger().error(text)
        self.publish_status("error", session_id=self.session_id, error=text)

    def flush(self) -> None:
        try:
            with self.lock:
                if self.writer is not None:
                    self.writer.maybe_flush()
        except (OSError, BagError) as exc:
            self.fail(exc)
            return
        if self.closing is None:
            self.watch_client()
        if self.closing is not None:
            event, deadline = self.closing
            now = time.monotonic()
            with self.lock:
                pending = self.track.awaited(*_expectations(event))
            if (not pending and now - self.last_data_t > QUIET_S) or now > deadline:
                if pending:
                    self.get_logger().error(
                        f"session {self.session_id}: closing after {self.p['drain_s']:g} s "
                        f"still waiting for {len(pending)} items, e.g. {pending[0]}"
                    )
                self.closing = None
                self.close(event)

    def watch_client(self) -> None:
        """A session whose client died without its end event must not hold the bag (and so
        the graph) forever: after ``client_timeout_s`` without the client node, close it."""
        now = time.monotonic()
        if self.writer is None or not self.client or now < self.next_client_check:
            return
        self.next_client_check = now + 0.5
        if self.client in self.get_fully_qualified_node_names():
            self.client_missing_since = None
            return
        if self.client_missing_since is None:
            self.client_missing_since = now
            return
        if now - self.client_missing_since < self.p["client_timeout_s"]:
            return
        why = (
            f"session client {self.client} left the graph without ending session "
            f"{self.session_id} (killed?); bag closed as client_lost"
        )
        self.get_logger().error(why)
        self.client = ""
        self.closing = ({"event": "client_lost", "summary": {"error": why}}, now)

    # -- sessions ---------------------------------------------------------------------------
    def on_session(self, msg: String) -> None:
        try:
            event = json.loads(msg.data)
        except json.JSONDecodeError:
            self.get_logger().warning(f"ignoring a non-JSON session event: {msg.data[:80]!r}")
            return
        if not isinstance(event, dict):
            self.warn_once(f"ignoring a session event that is not a JSON object: {msg.data[:80]!r}")
            return
        kind = event.get("event")
        sid = event.get("session_id")
        sid = sid if isinstance(sid, str) else ""  # null or a number is no session id
        nonce = _short_text(event.get("nonce"))
        if kind == "start" and sid and self.writer is not None:
            if sid == self.session_id and nonce == self.nonce:
                # A repeated start of the session being recorded (the client repeats it until
                # it sees this status, which another session's refusal may have replaced).
                self.publish_status("recording", session_id=sid)
            else:  # another session - or another client reusing the id being recorded
                self.refuse(sid, nonce)
            return
        if kind == "start" and sid:
            opts = event.get("options")
            group = opts.get("bag_group", "") if isinstance(opts, dict) else ""
            if not self.open(sid, nonce, expected_latched(opts), group):
                return  # refused (unsafe id, unwritable root): nothing written anywhere
            self.client = _short_text(event.get("client"))
            self.client_missing_since = None
        if self.writer is None or sid != self.session_id:
            return  # no bag, or another session's event: not this bag's
        if self.nonce and nonce != self.nonce:
            self.warn_once(f"ignoring a {kind!r} event for session {sid} from another client")
            return
        self.on_message(Topics.SESSION, _serialized_string(msg.data))
        if kind == "end":
            # Blocks travel on other topics and may still be queued (or being repaired by
            # DDS) behind this event: close once every run begun has its last block on every
            # block topic (at most drain_s).
            self.closing = (event, time.monotonic() + self.p["drain_s"])

    def refuse(self, session_id: str, nonce: str) -> None:
        """A start while another session's bag is open: refuse it, keep recording that one."""
        if session_id == self.session_id:
            text = (
                f"session id {session_id} is already being recorded by another client (bag "
                f"{self.bag_dir}); give this session another id (--session-id)"
            )
        else:
            text = (
                f"session {self.session_id} is being recorded (bag {self.bag_dir}); a graph "
                f"runs one session at a time: start session {session_id} after it has ended"
            )
        self.get_logger().warning(f"refused session {session_id}: {text}")
        self.publish_status("error", session_id=session_id, error=text, bag="", nonce=nonce)

    def open(
        self,
        session_id: str,
        nonce: str = "",
        expected: tuple[str, ...] = EXPECTED_LATCHED,
        group: object = "",
    ) -> bool:
        """Open the session's bag; False (status ``error`` published) when it cannot.

        ``nonce`` (from the start event) is echoed in every status of this session, so its
        client never mistakes a stale latched status (an earlier run with the same id) for
        the answer to its own start."""
        try:  # the id becomes a directory name: it must stay one path component
            check_session_id(session_id)
            parts = bag_parts(session_id, group)
        except InvalidIdError as exc:
            self.get_logger().error(f"refusing to open a bag: {exc}")
            self.publish_status("error", error=str(exc), session_id=session_id, bag="", nonce=nonce)
            return False
        self.closing = None
        bag_dir = self.root.joinpath(*parts)
        writer = None
        try:
            writer = BagWriter(bag_dir, chunk_size_bytes=self.p["chunk_size_bytes"])
            writer.set_custom_data("session_id", session_id)
            if len(parts) == 2:
                writer.set_custom_data("bag_group", parts[0])
            writer.set_custom_data("software_versions", json.dumps(software_versions()))
            for topic, type_name in self.types.items():
                writer.add_topic(topic, type_name, [self.qos[topic]])
            with self.lock:
                carried = dict(self.carried)
            for topic, data in carried.items():  # e.g. the rig description
                writer.write(topic, data, time.time_ns())
        except (BagError, OSError) as exc:
            if isinstance(exc, OSError):
                text = (
                    f"cannot create bag {bag_dir} ({exc.strerror or exc}): set "
                    f"recorder.bag_root (now {self.root}) to a writable directory"
                )
            else:
                text = f"cannot open bag for session {session_id}: {exc}"
            self.get_logger().error(text)
            self.publish_status("error", error=text, session_id=session_id, bag="", nonce=nonce)
            if writer is not None:
                try:
                    writer.close()
                except (BagError, OSError):
                    pass
            return False
        with self.lock:
            self.writer, self.session_id, self.bag_dir = writer, session_id, bag_dir
            self.nonce = nonce
            self.track = Completeness(BLOCK_TOPICS, expected, SOLO_BLOCK_TOPICS)
        self.get_logger().info(f"session {session_id}: recording to {bag_dir}")
        self.publish_status("recording", session_id=session_id)
        return True

    def close(self, event: dict) -> None:
        with self.lock:
            writer, self.writer = self.writer, None
            track = self.track
        if writer is None:
            return
        missing = track.problems(*_expectations(event))
        try:
            writer.set_custom_data("session_end", str(event.get("event", "")))
            if missing:
                writer.set_custom_data(INCOMPLETE_KEY, json.dumps(missing))
            counts = writer.counts
            writer.close()
        except (OSError, BagError) as exc:
            self.writer = writer
            self.fail(exc)
            return
        total = sum(counts.values())
        self.get_logger().info(f"session {self.session_id}: bag closed, {total} messages")
        if missing:
            self.get_logger().error(
                f"session {self.session_id}: the bag misses data ({len(missing)} items, see "
                f"`nbvs bag info {self.bag_dir}`), e.g. {missing[0]}"
            )
        self.publish_status(
            "closed",
            session_id=self.session_id,
            messages=total,
            counts=counts,
            incomplete=missing,
        )

    def publish_status(self, state: str, **extra) -> None:
        info = {"state": state, "bag": str(getattr(self, "bag_dir", ""))}
        if extra.get("session_id") == self.session_id:
            info["nonce"] = self.nonce  # this session's statuses carry its start's nonce
        info.update(extra)
        self.pub_status.publish(String(data=json.dumps(info)))

    def before_shutdown(self) -> None:
        self.close({"event": "shutdown"})


def main() -> int:
    return run_node(Recorder, num_threads=1)


if __name__ == "__main__":
    raise SystemExit(main())
