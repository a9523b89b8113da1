"""The recorder node alone over DDS: one session at a time, unwritable bag roots, completeness.

The recorder is built in the test's process (``inproc``: its executable's parameter file, one
executor) on the test's domain; the test plays the session client (the project's RecorderLink)
and the publishing nodes, so every fault is injected exactly.
Bags are read back with the project's BagReader and with ``rosbags`` (tests/bag interop).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from nbvs_ros.bag import BagReader, deserialize
from nbvs_ros.graph import BLOCK_QOS, EVENT_QOS, LATCHED_QOS, Topics
from nbvs_ros.session import SessionError
from tests.bag import run_interop

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]
NBVS = str(Path(sys.executable).parent / "nbvs")
N = 100  # samples per test block


class Rig:
    """The recorder (built in-process) plus session links and publishers of the test."""

    def __init__(self, inproc, bag_root: Path, drain_s: float = 1.0, overrides=None):
        self.inproc = inproc
        values = {"bag_root": str(bag_root), "drain_s": drain_s, **(overrides or {})}
        inproc.start("recorder", overrides={"recorder": values})
        self.node = inproc.client
        self.said: list[str] = []

    def check_alive(self) -> None:
        """NodeDied (a SessionError) if a recorder callback raised: its spin ended."""
        self.inproc.check_alive()

    def link(self, name: str):
        """A RecorderLink on its own node (one per session client, as two `nbvs measure`)."""
        from nbvs_ros.session.graph_client import GraphClient
        from nbvs_ros.session.recording import RecorderLink

        node = self.inproc.add_client(name)
        link = RecorderLink(GraphClient(node, self.check_alive, say=self.said.append))
        # Both clients see the recorder before either starts (as in a running graph).
        deadline = time.monotonic() + 20
        while link.pub_session.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "recorder never subscribed /nbvs/session"
            self.check_alive()
            time.sleep(0.05)
        return link

    def publisher(self, msg_type, topic: str, qos):
        pub = self.node.create_publisher(msg_type, topic, qos.profile())
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() == 0:
            assert time.monotonic() < deadline, f"recorder never subscribed {topic}"
            time.sleep(0.05)
        return pub

    def log(self, wait_for: str = "", count: int = 1) -> str:
        """What the recorder logged (/rosout); with ``wait_for``, once that text is in it
        ``count`` times (or as it is after the wait: the caller's assertion says what)."""
        if not wait_for:
            return self.inproc.log("recorder")
        return self.inproc.wait_log("recorder", wait_for, count=count)


@pytest.fixture
def rig_factory(inproc):
    def make(bag_root: Path, drain_s: float = 1.0, overrides=None) -> Rig:
        return Rig(inproc, bag_root, drain_s, overrides)

    return make


def blocks(run_id: str, signal: str, n_blocks: int, skip=(), drop_last=False):
    """SignalBlocks of one run (N samples each); block indices in ``skip`` are not sent."""
    from nbvs_ros.msgconv import make_block

    out = []
    for i in range(n_blocks):
        if i in skip or (drop_last and i == n_blocks - 1):
            continue
        out.append(
            make_block(
                run_id,
                signal,
                "N",
                np.full(N, float(i)),
                first_sample_index=i * N,
                sample_rate_hz=50_000.0,
                block_index=i,
                last=i == n_blocks - 1,
                record_start_index=0,
                record_length=n_blocks * N,
                surface="soft",
            )
        )
    return out


def waveform(wid: str):
    from nbvs_msgs.msg import Waveform

    wf = Waveform(waveform_id=wid, kind="test", unit="N", sample_rate_hz=50_000.0)
    wf.samples = [0.0, 1.0, 2.0]
    return wf


def test_second_session_is_refused_and_the_first_bag_stays_open(tmp_path, rig_factory):
    """B starts 0.3 s after A's bag opened: A records on, B fails at once naming A."""
    from nbvs_msgs.msg import SignalBlock

    rig = rig_factory(tmp_path / "bags")
    link_a, link_b = rig.link("client_a"), rig.link("client_b")
    force = rig.publisher(SignalBlock, Topics.FORCE, BLOCK_QOS)
    box: dict = {}

    def start_a() -> None:
        box["bag_a"] = link_a.start("sess-a", {})

    th = threading.Thread(target=start_a, daemon=True)
    th.start()
    # B starts 0.3 s after A's bag is open (on a loaded machine A's start alone can take
    # longer than 0.3 s, and then B would rightly win and A be refused).
    deadline = time.monotonic() + 20
    while link_b._by_session.get("sess-a", {}).get("state") != "recording":
        assert time.monotonic() < deadline and th.is_alive(), f"A never started: {box}"
        time.sleep(0.02)
    time.sleep(0.3)
    t0 = time.monotonic()
    with pytest.raises(SessionError) as refused:
        link_b.start("sess-b", {})
    assert time.monotonic() - t0 < 3.0, "the second session must fail at once"
    th.join(timeout=20)
    assert box.get("bag_a", "").endswith("sess-a"), box
    msg = str(refused.value)
    assert "sess-a is being recorded" in msg and "one session at a time" in msg, msg
    assert "\n" not in msg

    # A records on into its still open bag; B's events are not written into it.
    for b in blocks("sess-a-it01-soft", "force", 5):
        force.publish(b)
    link_b.event("end", "sess-b", summary={"error": "refused"})
    st = link_a.stop("sess-a", {"note": "A finished"})
    assert st["state"] == "closed" and st["counts"][Topics.FORCE] == 5, st
    assert not (tmp_path / "bags" / "sess-b").exists()

    reader = BagReader(tmp_path / "bags" / "sess-a")
    assert reader.complete and reader.custom_data["session_end"] == "end"
    events = [json.loads(deserialize(t, d).data) for _, t, _, d in reader.messages(Topics.SESSION)]
    assert [(e["event"], e["session_id"]) for e in events] == [
        ("start", "sess-a"),
        ("end", "sess-a"),
    ]
    got = run_interop(tmp_path / "bags" / "sess-a")
    assert got["runs"] == {"sess-a-it01-soft": 5 * N}
    assert "Traceback" not in rig.log()
    rig.check_alive()


@pytest.mark.fault
def test_unwritable_bag_root_fails_the_session_at_once_and_recorder_lives(tmp_path, rig_factory):
    """bag_root below a regular file (root ignores chmod): status error naming the cause."""
    afile = tmp_path / "afile"
    afile.write_text("not a directory\n")
    rig = rig_factory(afile / "bags")
    link = rig.link("client")
    for sid in ("s-first", "s-second"):  # the recorder answers every time: it stays alive
        t0 = time.monotonic()
        with pytest.raises(SessionError) as info:
            link.start(sid, {})
        assert time.monotonic() - t0 < 5.0
        msg = str(info.value)
        assert str(afile / "bags") in msg and "recorder.bag_root" in msg, msg
        assert "writable directory" in msg and "\n" not in msg
    rig.check_alive()
    time.sleep(1.5)  # a dead spin thread would end the process within ~0.2 s
    rig.check_alive()
    log = rig.log("cannot create bag", count=2)
    assert "Traceback" not in log
    assert log.count("cannot create bag") == 2, log


@pytest.mark.fault
def test_bag_says_which_runs_and_topics_miss_data(tmp_path, rig_factory):
    """Injected gaps, a missing last block, a missing run and missing latched outputs."""
    from nbvs_msgs.msg import RigParameters, SignalBlock, Waveform

    rig = rig_factory(tmp_path / "bags", drain_s=1.0)
    link = rig.link("client")
    force = rig.publisher(SignalBlock, Topics.FORCE, BLOCK_QOS)
    command = rig.publisher(SignalBlock, Topics.COMMAND, BLOCK_QOS)
    traj = rig.publisher(Waveform, Topics.TRAJECTORY, LATCHED_QOS)
    rigp = rig.publisher(RigParameters, Topics.RIG, LATCHED_QOS)
    link.start("s3", {})
    traj.publish(waveform("s3-traj"))
    rigp.publish(RigParameters(session_id="s3"))
    sent = {
        (Topics.FORCE, "s3-it01-soft"): blocks("s3-it01-soft", "force", 8, skip=(3, 4)),
        (Topics.COMMAND, "s3-it01-soft"): blocks("s3-it01-soft", "command", 8),
        (Topics.FORCE, "s3-replay-hard"): blocks("s3-replay-hard", "force", 6),
        (Topics.COMMAND, "s3-replay-hard"): blocks("s3-replay-hard", "command", 6, drop_last=True),
    }
    for (topic, _run), msgs in sent.items():
        pub = force if topic == Topics.FORCE else command
        for m in msgs:
            pub.publish(m)
    summary = {
        "miic": {"iterations": [{"run_id": "s3-it01-soft"}, {"run_id": "s3-it02-soft"}]},
        "hard_run_id": "s3-replay-hard",
    }
    st = link.stop("s3", summary)
    want = [
        f"{Topics.FORCE} run s3-it01-soft: 1 gap(s), 2 blocks / {2 * N} samples lost "
        "(first: blocks 3-4)",
        f"{Topics.FORCE} run s3-it02-soft: not recorded",
        f"{Topics.COMMAND} run s3-it02-soft: not recorded",
        f"{Topics.COMMAND} run s3-replay-hard: no last block (after block 4)",
        f"{Topics.LEARNED_INPUT}: no message",
        f"{Topics.SPECTRUM}: no message",
        f"{Topics.PRONY}: no message",
    ]
    assert sorted(st["incomplete"]) == sorted(want), st["incomplete"]
    assert any("the bag misses data (7 items" in s for s in rig.said), rig.said

    bag = tmp_path / "bags" / "s3"
    reader = BagReader(bag)
    assert json.loads(reader.custom_data["nbvs.incomplete"]) == st["incomplete"]
    # The independent truth: what the bag holds, read back block by block.
    held: dict[tuple[str, str], list[int]] = {}
    for topic, typ, _t, data in reader.messages([Topics.FORCE, Topics.COMMAND]):
        m = deserialize(typ, data)
        held.setdefault((topic, m.run_id), []).append(m.block_index)
    assert held == {k: [m.block_index for m in v] for k, v in sent.items()}

    info = subprocess.run(
        [NBVS, "bag", "info", str(bag)], capture_output=True, text=True, timeout=60
    )
    assert info.returncode == 0 and "Traceback" not in info.stderr, info.stderr
    assert "data missing" in info.stdout.splitlines()[0], info.stdout
    for line in want:
        assert f"  - {line}" in info.stdout, info.stdout


def test_complete_session_has_no_incomplete_marker(tmp_path, rig_factory):
    from nbvs_msgs.msg import SignalBlock

    rig = rig_factory(tmp_path / "bags")
    link = rig.link("client")
    force = rig.publisher(SignalBlock, Topics.FORCE, BLOCK_QOS)
    link.start("s4", {})
    for b in blocks("s4-it01-soft", "force", 4):
        force.publish(b)
    st = link.stop("s4", {"error": "a failed session: latched outputs are not expected"})
    assert st["incomplete"] == []
    reader = BagReader(tmp_path / "bags" / "s4")
    assert "nbvs.incomplete" not in reader.custom_data
    assert "misses data" not in rig.log()


@pytest.mark.fault
def test_outputs_arriving_after_the_end_event_are_still_recorded(tmp_path, rig_factory):
    """The 'end' event overtakes the latched outputs and the hard run (other writers; a big
    message repaired by DDS comes late): the bag waits for what the summary implies."""
    from nbvs_msgs.msg import ComplianceSpectrum, PronySeries, RigParameters, SignalBlock, Waveform

    rig = rig_factory(tmp_path / "bags", drain_s=8.0)
    link = rig.link("client")
    force = rig.publisher(SignalBlock, Topics.FORCE, BLOCK_QOS)
    pubs = {
        topic: rig.publisher(typ, topic, LATCHED_QOS)
        for topic, typ in (
            (Topics.TRAJECTORY, Waveform),
            (Topics.RIG, RigParameters),
            (Topics.LEARNED_INPUT, Waveform),
            (Topics.SPECTRUM, ComplianceSpectrum),
            (Topics.PRONY, PronySeries),
        )
    }
    link.start("s6", {})
    pubs[Topics.TRAJECTORY].publish(waveform("s6-traj"))
    pubs[Topics.RIG].publish(RigParameters(session_id="s6"))
    for b in blocks("s6-it01-soft", "force", 4):
        force.publish(b)
    summary = {"miic": {"iterations": [{"run_id": "s6-it01-soft"}]}, "hard_run_id": "s6-hard"}
    box: dict = {}
    th = threading.Thread(target=lambda: box.update(st=link.stop("s6", summary)), daemon=True)
    th.start()
    time.sleep(1.0)  # well past the recorder's 0.3 s of silence after 'end'
    pubs[Topics.LEARNED_INPUT].publish(waveform("s6-learned"))
    for b in blocks("s6-hard", "force", 3):
        force.publish(b)
    pubs[Topics.SPECTRUM].publish(ComplianceSpectrum(session_id="s6"))
    pubs[Topics.PRONY].publish(PronySeries(session_id="s6"))
    th.join(timeout=30)
    reader = BagReader(tmp_path / "bags" / "s6")
    for topic in pubs:
        assert reader.counts.get(topic) == 1, (topic, reader.counts)
    assert reader.counts[Topics.FORCE] == 7
    (wf,) = [deserialize(t, d) for _, t, _, d in reader.messages(Topics.LEARNED_INPUT)]
    assert wf.waveform_id == "s6-learned"
    assert box["st"]["incomplete"] == [], box["st"]["incomplete"]


def _bare_link(ros_context, executor, said: list[str], check_alive=lambda: None):
    from rclpy.node import Node

    from nbvs_ros.session.graph_client import GraphClient
    from nbvs_ros.session.recording import RecorderLink

    node = Node("bare_client", context=ros_context)
    executor.add_node(node)
    return RecorderLink(GraphClient(node, check_alive, say=said.append))


def test_session_waits_for_a_recorder_still_being_discovered(tmp_path, inproc):
    """The session starts while the recorder is still starting: it waits, it is recorded."""
    from nbvs_ros.session.graph_client import GraphClient
    from nbvs_ros.session.recording import RecorderLink

    said: list[str] = []
    link = RecorderLink(
        GraphClient(inproc.add_client("bare_client"), lambda: None, say=said.append)
    )
    # Built 1 s from now, while the session below already waits for it (as a slow start-up).
    later = inproc.build_later(1.0, "recorder", overrides={"recorder": {"bag_root": str(tmp_path)}})
    assert "recorder" not in link.graph.node.get_node_names()  # not discovered yet
    bag = link.start("s-late", {})
    assert bag == str(tmp_path / "s-late"), said
    assert not any("not recorded" in s for s in said), said
    st = link.stop("s-late", {"error": "test"})
    assert st["state"] == "closed"
    later.join()


def test_no_recorder_fails_clearly_unless_recording_is_off(ros_context, executor, monkeypatch):
    from nbvs_ros.session import recording

    monkeypatch.setattr(recording, "RECORDER_WAIT_S", 1.5)
    said: list[str] = []
    link = _bare_link(ros_context, executor, said)
    t0 = time.monotonic()
    with pytest.raises(SessionError) as info:
        link.start("s-none", {})
    assert time.monotonic() - t0 < 5.0
    msg = str(info.value)
    assert "no recorder in the graph" in msg and "--no-record" in msg and "\n" not in msg, msg
    assert link.start("s-none", {}, required=False) == ""
    assert said == ["recording off (--no-record): this session is not recorded"]


def test_a_status_for_another_session_does_not_hide_ours(ros_context, executor):
    """closed(A) then at once error(B) (B refused as A closes): A still sees its closed."""
    from std_msgs.msg import String

    link = _bare_link(ros_context, executor, [])
    link._on_status(String(data=json.dumps({"state": "closed", "session_id": "A", "bag": "x"})))
    link._on_status(String(data=json.dumps({"state": "error", "session_id": "B", "error": "no"})))
    assert link._wait_status("A", "closed", 1.0)["bag"] == "x"
    with pytest.raises(SessionError, match="recorder: no"):
        link._wait_status("B", "recording", 1.0)


@pytest.mark.fault
def test_a_client_that_dies_without_ending_does_not_hold_the_graph(
    tmp_path, rig_factory, fault_ledger
):
    """The session client is killed (no end event): the recorder closes its bag as
    client_lost after client_timeout_s, and the next session can record."""
    rig = rig_factory(tmp_path / "bags")
    with fault_ledger.inject("client_killed", "session client gone without end"):
        doomed = rig.link("doomed_client")
        assert doomed.start("sess-dead", {}).endswith("sess-dead")
        # The client's node disappears from the graph as when its process is SIGKILLed.
        rig.inproc.remove(doomed.graph.node)
        nxt = rig.link("next_client")
        t0 = time.monotonic()
        bag = ""
        while not bag and time.monotonic() - t0 < 30:
            try:
                bag = nxt.start("sess-next", {})
            except SessionError as exc:
                assert "sess-dead is being recorded" in str(exc), exc
                time.sleep(1.0)
        assert bag.endswith("sess-next"), "the dead client's bag held the graph"
        reader = BagReader(tmp_path / "bags" / "sess-dead")
        assert reader.complete and reader.custom_data["session_end"] == "client_lost"
        rig.log("client_lost")
        assert "doomed_client" in rig.log() and "client_lost" in rig.log()
        nxt.stop("sess-next", {"note": "done"})


@pytest.mark.fault
def test_hostile_session_events_cannot_take_over_the_open_bag(tmp_path, rig_factory, fault_ledger):
    """While A records: a start with an empty id naming a ghost client, another client
    reusing A's id, an `end` for A without A's nonce and a malformed summary from A itself
    neither close, steal nor kill anything (review findings)."""
    from std_msgs.msg import String

    rig = rig_factory(tmp_path / "bags", overrides={"client_timeout_s": 1.0})
    link_a = rig.link("client_a")
    with fault_ledger.inject("hostile_request", "session events against an open bag"):
        assert link_a.start("sess-a", {}).endswith("sess-a")
        events = rig.publisher(String, Topics.SESSION, EVENT_QOS)
        for ev in (
            {"event": "start", "session_id": "", "client": "/ghost"},
            {"event": "start", "session_id": None, "client": "/ghost"},
            {"event": "end", "session_id": "sess-a", "summary": {"note": "not A's"}},
        ):
            events.publish(String(data=json.dumps(ev)))
        with pytest.raises(SessionError, match="already being recorded by another client"):
            rig.link("client_c").start("sess-a", {})
        time.sleep(2.5)  # > client_timeout_s: a ghost client would have closed the bag by now
        status = link_a.recorder_status
        assert status.get("state") != "closed", status
        # A's own end with a malformed summary closes the bag; the recorder survives it.
        st = link_a.stop("sess-a", {"miic": "not a dict", "hard_run_id": ["x"]})
        assert st["state"] == "closed"
        rig.check_alive()
        reader = BagReader(tmp_path / "bags" / "sess-a")
        assert reader.complete and reader.custom_data["session_end"] == "end"
        kinds = [
            json.loads(deserialize(t, d).data) for _, t, _, d in reader.messages(Topics.SESSION)
        ]
        assert [(e["event"], e["session_id"]) for e in kinds] == [
            ("start", "sess-a"),
            ("end", "sess-a"),
        ]


def test_a_stale_latched_status_does_not_answer_a_new_start(tmp_path, rig_factory):
    """An id refused earlier (its error is the latched status) starts fine once the cause is
    gone: the new start is answered by its own status, not the old one."""
    root = tmp_path / "bags"
    root.mkdir()
    (root / "again").write_text("a file where the bag directory should go")
    rig = rig_factory(root)
    with pytest.raises(SessionError):
        rig.link("first").start("again", {})
    (root / "again").unlink()
    link = rig.link("second")
    assert link.start("again", {}).endswith("again")
    assert link.stop("again", {"note": "ok"})["state"] == "closed"
