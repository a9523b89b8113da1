"""A recorded session's bag (checked in, ``tests/fixtures/bags/short-session``, recorded by
``nbvs demo``): readable by rosbags alone, complete, and enough to re-analyse.

Truths: rosbags in a clean process (no project code), the bag's own metadata.yaml and the
rig's configured values (config/).  How the *live* graph records (its JSON names its bag,
re-analysis reproduces the live fit) is tested live in ``test_recorded_sessions.py``; a
killed recorder's bag and ``nbvs bag recover`` in the kill matrix
(``tests/nodes/test_node_failures.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from nbvs_ros.bag import BagReader, BagWriter, deserialize
from nbvs_ros.graph import Topics
from nbvs_ros.launch import default_config_dir
from tests.bag import run_interop
from tests.helpers.fixture_bags import FIXTURE_BAGS, fixture_bag, fixture_bag_names

NBVS = str(Path(sys.executable).parent / "nbvs")
#: The checked-in fixture folder must stay small (it is in every clone): 3 MB.
MAX_FIXTURE_BYTES = 3 * 1024 * 1024


@pytest.fixture(scope="module")
def demo():
    bag, result = fixture_bag()
    return result, bag


def test_fixture_bags_are_small():
    total = sum(f.stat().st_size for f in FIXTURE_BAGS.rglob("*") if f.is_file())
    assert 0 < total <= MAX_FIXTURE_BYTES, f"{total} B: shorten scripts/make_test_bags.py"


@pytest.mark.parametrize("name", fixture_bag_names())
def test_checked_in_bags_read_with_this_reader_and_the_mcap_library(name):
    """Each checked-in bag, against its own metadata.yaml (what the recorder wrote): the
    project's reader finds it complete and decodes every message; the external ``mcap``
    library (if installed) reads the same messages per topic.  A reader change that breaks
    old bags fails here; so does a bag made stale by a format change (regenerate it with
    scripts/make_test_bags.py)."""
    bag = FIXTURE_BAGS / name
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    want = {
        t["topic_metadata"]["name"]: t["message_count"]
        for t in meta["topics_with_message_count"]
        if t["message_count"]
    }
    reader = BagReader(bag)
    assert reader.complete, name
    assert reader.message_count == meta["message_count"] == sum(want.values())
    decoded: dict[str, int] = {}
    for topic, typ, _t, data in reader.messages(list(want)):
        deserialize(typ, data)
        decoded[topic] = decoded.get(topic, 0) + 1
    assert decoded == want

    mcap_reader = pytest.importorskip("mcap.reader")
    (path,) = [bag / f["path"] for f in meta["files"]]
    per_topic: dict[str, int] = {}
    with path.open("rb") as f:
        for _schema, channel, _message in mcap_reader.make_reader(f).iter_messages():
            per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
    assert per_topic == want


def test_rosbags_alone_decodes_every_message(demo):
    result, bag = demo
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
    result, bag = demo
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
    # the sensor's calibration as configured (config/deflection_sensor.yaml)
    cfg = yaml.safe_load((default_config_dir() / "deflection_sensor.yaml").read_text())
    cfg = cfg["deflection_sensor"]["ros__parameters"]
    rig = [deserialize(t, d) for _, t, _, d in reader.messages(Topics.RIG)][-1]
    assert rig.spring_constant_n_per_m == cfg["spring_constant_n_per_m"] == 0.065
    assert rig.sensitivity_m_per_v == cfg["sensitivity_m_per_v"] == 85e-9
    assert "compliance_estimator" in json.loads(rig.parameters_json)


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
    result, bag = demo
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
