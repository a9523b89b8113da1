"""A demo session's bag: readable by rosbags alone, complete, and re-analysable exactly."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from nbvs_ros.bag import BagReader, BagWriter, deserialize
from nbvs_ros.graph import Topics
from tests.bag import run_interop

pytestmark = [pytest.mark.ros, pytest.mark.slow]
NBVS = str(Path(sys.executable).parent / "nbvs")


@pytest.fixture(scope="module")
def demo(demo_run):
    work, result, bag, _report = demo_run
    return work, result, bag


def test_session_json_names_the_bag(demo):
    work, result, bag = demo
    assert bag.parent == work / "bags" and bag.name == result["session_id"]
    assert (bag / "metadata.yaml").is_file()
    assert result["bag_messages"] == BagReader(bag).message_count


def test_rosbags_alone_decodes_every_message(demo):
    _, result, bag = demo
    got = run_interop(bag)  # separate python -I process: rosbags only, no project, no rclpy
    assert got["forbidden_loaded"] == []
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    want = {
        t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
    }
    # Topics the recorder declared but that carried nothing (e.g. /nbvs/rig/fault on a
    # fault-free run) are channels without messages for every reader alike.
    nonzero = {k: v for k, v in got["counts"].items() if v}
    assert got["decoded"] == nonzero == {k: v for k, v in want.items() if v}
    for latched in (
        Topics.TRAJECTORY,
        Topics.LEARNED_INPUT,
        Topics.SPECTRUM,
        Topics.PRONY,
        Topics.RIG,
    ):
        assert want.get(latched, 0) >= 1, f"{latched} missing from the bag"
    assert sum(want.values()) == meta["message_count"] == result["bag_messages"]


def test_bag_holds_everything_needed_to_reanalyse(demo):
    _, result, bag = demo
    reader = BagReader(bag)
    topics = set(reader.counts)
    for t in (
        Topics.TRAJECTORY,
        Topics.COMMAND,
        Topics.FORCE,
        Topics.DEFLECTION,
        Topics.ITERATION,
        Topics.RIG,
        Topics.PRONY,
        Topics.SPECTRUM,
        Topics.SESSION,
    ):
        assert t in topics, t
    runs: dict[str, set[str]] = {}
    for topic, typ, _t, data in reader.messages([Topics.COMMAND, Topics.FORCE]):
        runs.setdefault(deserialize(typ, data).run_id, set()).add(topic)
    for it in result["miic"]["iterations"]:
        assert runs[it["run_id"]] == {Topics.COMMAND, Topics.FORCE}
    assert result["hard_run_id"] in runs
    rig = [deserialize(t, d) for _, t, _, d in reader.messages(Topics.RIG)][-1]
    assert rig.spring_constant_n_per_m == 0.065 and rig.sensitivity_m_per_v == 85e-9
    assert "compliance_estimator" in json.loads(rig.parameters_json)


def test_reanalysis_reproduces_the_live_result_exactly(demo, tmp_path):
    _, result, bag = demo
    out = subprocess.run(
        [NBVS, "analyze", str(bag), "--json", str(tmp_path / "re.json")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    re = json.loads((tmp_path / "re.json").read_text())
    assert re["live_reproduced"] is True and "reproduced exactly" in out.stdout
    assert re["order"] == result["order"]
    assert re["prony"]["J0"] == result["prony"]["J0"]
    assert re["prony"]["J"] == result["prony"]["J"]
    assert re["prony"]["tau"] == result["prony"]["tau"]
    assert re["instantaneous_modulus_Pa"] == result["instantaneous_modulus_Pa"]
    # Changing a setting changes the answer (the re-analysis really reruns the fit).
    out = subprocess.run(
        [NBVS, "analyze", str(bag), "--method", "paper"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and "differs (settings changed)" in out.stdout


def copy_without(bag: Path, dest: Path, drop) -> Path:
    """A copy of ``bag`` without the messages for which ``drop(topic, msg)`` is true."""
    reader = BagReader(bag)
    with BagWriter(dest) as w:
        for name, info in reader.topics.items():
            w.add_topic(name, info.type)
        for topic, typ, t, data in reader.messages():
            if not drop(topic, deserialize(typ, data)):
                w.write(topic, data, t)
    return dest


def test_bag_without_hard_reference_run_is_refused(demo, tmp_path):
    _, result, bag = demo
    hard = result["hard_run_id"]

    def drop(topic, msg) -> bool:
        return getattr(msg, "run_id", "") == hard or (
            topic == Topics.SESSION and '"end"' in msg.data
        )

    cut = copy_without(bag, tmp_path / "nohard", drop)
    out = subprocess.run([NBVS, "analyze", str(cut)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "no hard-reference run" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.fault
def test_sigkill_recorder_then_recover(tmp_path, ros_context, executor, domain_id, fault_ledger):
    with fault_ledger.inject("kill", "recorder, then bag recover") as box:
        box["bytes_lost"] = _kill_recorder_and_recover(tmp_path, ros_context, executor, domain_id)


def _kill_recorder_and_recover(tmp_path, ros_context, executor, domain_id) -> int:
    """Bytes the crash cost the bag: the damaged file minus what was rebuilt from it."""
    from rclpy.node import Node

    from nbvs_ros.session import SessionOptions
    from tests.nodes.graph_helpers import Graph, run_session_in_thread

    node = Node("kill_recorder", context=ros_context)
    executor.add_node(node)
    graph = Graph(domain_id, node, workdir=tmp_path)  # the recorder writes ./bags/<session>
    try:
        th, box = run_session_in_thread(graph, SessionOptions(session_id="killrec"))
        deadline = time.monotonic() + 60
        while len(box["reports"]) < 2 and "error" not in box and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(box["reports"]) >= 2, box.get("error")
        graph.kill("recorder")
        th.join(timeout=15)
        assert "recorder" in box.get("error", "")
    finally:
        graph.stop()
    bag = tmp_path / "bags" / "killrec"
    info = subprocess.run(
        [NBVS, "bag", "info", str(bag)], capture_output=True, text=True, timeout=60
    )
    assert info.returncode == 0 and "Traceback" not in info.stderr, info.stderr
    assert "missing:" in info.stdout and "nbvs bag recover" in info.stdout, info.stdout
    rec = subprocess.run(
        [NBVS, "bag", "recover", str(bag)], capture_output=True, text=True, timeout=120
    )
    assert rec.returncode == 0, rec.stderr
    assert "lost" in rec.stdout
    reader = BagReader(bag)
    assert reader.complete
    # Every recovered run's blocks are contiguous from block 0: whole chunks came back.
    seen: dict[tuple[str, str], list[int]] = {}
    for topic, typ, _t, data in reader.messages([Topics.FORCE, Topics.COMMAND]):
        m = deserialize(typ, data)
        seen.setdefault((topic, m.run_id), []).append(m.block_index)
    assert seen, "nothing recovered"
    for key, idx in seen.items():
        assert idx == list(range(len(idx))), key
    assert list(bag.glob("*.damaged")), "the damaged file must be kept"
    # What the crash cost: the unreadable tail after the last complete chunk, as recover
    # reports it; the README promises at most the chunk being written (2 MiB).
    m = re.search(r"(\d+) bytes after the last complete chunk were unreadable", rec.stdout)
    lost = int(m.group(1)) if m else 0
    assert lost <= 2 * 1024 * 1024 + 64 * 1024, rec.stdout
    return lost
