"""Whole sessions over DDS recorded by the recorder node: what the bag holds and what it says.

* One graph, three short sessions (1 s trajectories; no fit number is asserted here):
  a demo-like session alone: every latched output (learned input included) and the action
  feedback/status topics are in the bag, ``rosbags`` alone decodes all of it, the bag is not
  marked incomplete, the recorder's log has no warning, the session names its bag and
  ``nbvs analyze`` of the bag reproduces the live fit exactly; then two sessions started
  together: one is refused at once, the other's bag holds only its own session.
* Tiny blocks (z_piezo_driver block_samples 16, thousands of messages per second): the bag
  either holds every run without gaps or says exactly which runs and topics have them, and
  ``nbvs bag info`` prints it.  The truth is recomputed from the bag's own blocks.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from rclpy.node import Node

from nbvs_ros.bag import BagReader, deserialize
from nbvs_ros.commands.report import session_report
from nbvs_ros.graph import BLOCK_TOPICS, Topics
from nbvs_ros.launch import default_config_dir
from nbvs_ros.msgconv import trajectory_spec
from nbvs_ros.session import SessionClient, SessionError, SessionOptions
from tests.bag import run_interop
from tests.nodes.graph_helpers import Graph

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(400)]
NBVS = str(Path(sys.executable).parent / "nbvs")
FEEDBACK = (
    "/nbvs/learn_trajectory/_action/feedback",
    "/nbvs/execute_waveform/_action/feedback",
)
LATCHED = (Topics.TRAJECTORY, Topics.RIG, Topics.LEARNED_INPUT, Topics.SPECTRUM, Topics.PRONY)


def run_session(tmp_path: Path, node, domain_id: int, opts, config_dir: Path | None = None):
    graph = Graph(domain_id, node, config_dir=config_dir, workdir=tmp_path)
    try:
        try:
            result, error = graph.client.run(opts, lambda _r: None), ""
        except SessionError as exc:
            result, error = None, str(exc)
        recorder_log = graph.log("recorder")
    finally:
        graph.stop()
    return result, error, recorder_log, tmp_path / "bags" / opts.session_id


def _short(session_id: str) -> SessionOptions:
    """A 2-iteration session on a 1 s trajectory (the server's other settings)."""
    return SessionOptions(
        session_id=session_id, max_iterations=2, spec=trajectory_spec(duration_s=1.0)
    )


def test_sessions_on_one_graph_record_quietly_and_one_at_a_time(
    tmp_path, ros_context, executor, domain_id
):
    """A session alone (recorded quietly, re-analysed exactly), then two started together
    on the same graph (one refused at once naming the other)."""
    nodes = {k: Node(f"client_{k}", context=ros_context) for k in ("rec", "ta", "tb")}
    for n in nodes.values():
        executor.add_node(n)
    graph = Graph(domain_id, nodes["rec"], workdir=tmp_path)
    try:
        try:
            result = graph.client.run(_short("recdemo"), lambda _r: None)
        except SessionError as exc:
            raise AssertionError(f"the session alone failed: {exc}") from None
        quiet_log = graph.log("recorder")  # before the second pair's refusal
        clients = {
            sid: SessionClient(n, graph.check_alive, say=graph.lines.append)
            for sid, n in nodes.items()
            if sid != "rec"
        }
        race = _race(graph, clients)
        recorder_log = graph.log("recorder")
    finally:
        graph.stop()
    _check_recorded_quietly(tmp_path, result, quiet_log)
    _check_reanalysis_is_exact(tmp_path, result)
    _check_one_at_a_time(tmp_path, race, recorder_log)


def _check_recorded_quietly(tmp_path: Path, result: dict, log: str) -> None:
    bag = tmp_path / "bags" / "recdemo"
    # The session names its bag, where the recorder (working directory tmp_path) put it.
    assert Path(result["bag"]).resolve() == bag.resolve(), result["bag"]
    assert (bag / "metadata.yaml").is_file()
    reader = BagReader(bag)
    assert result["bag_messages"] == reader.message_count
    for topic in LATCHED:
        assert reader.counts.get(topic, 0) >= 1, (topic, reader.counts)
    assert reader.counts[Topics.LEARNED_INPUT] == 1
    assert reader.counts[Topics.ITERATION] == 2, reader.counts
    for topic in FEEDBACK:
        assert reader.counts.get(topic, 0) > 0, (topic, dict(reader.counts))
    # One feedback per learning iteration (the learner's), nothing of other goals.
    assert reader.counts[FEEDBACK[0]] == 2, dict(reader.counts)
    assert reader.topics[FEEDBACK[0]].type == "nbvs_msgs/action/LearnTrajectory_FeedbackMessage"
    # rosbags decodes every message (feedback included) from the bag's own schemas.
    got = run_interop(bag)
    assert got["decoded"] == {k: v for k, v in reader.counts.items() if v}
    # The learned input recorded is the one the session learned.
    (wf,) = [deserialize(t, d) for _, t, _, d in reader.messages(Topics.LEARNED_INPUT)]
    assert wf.waveform_id == "recdemo-learned"
    # Happy path: nothing on the recorder's warning/error channels.
    noisy = [line for line in log.splitlines() if "[WARN]" in line or "[ERROR]" in line]
    assert noisy == [], noisy
    assert reader.complete and "nbvs.incomplete" not in reader.custom_data
    assert result["bag_incomplete"] == [], result["bag_incomplete"]


def _check_reanalysis_is_exact(tmp_path: Path, result: dict) -> None:
    """``nbvs analyze`` of the live session's bag reproduces the live fit bit for bit, and
    really refits (another method gives another answer); the bag's report shows the live
    fit too."""
    bag = tmp_path / "bags" / "recdemo"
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
    out = subprocess.run(
        [NBVS, "analyze", str(bag), "--method", "paper"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0 and "differs (settings changed)" in out.stdout, out.stdout
    page = session_report(bag, tmp_path / "report")
    shown = json.loads((page.parent / "results.json").read_text())
    assert shown["prony"]["tau"] == result["prony"]["tau"]


def _race(graph, clients: dict) -> dict[str, dict]:
    """Sessions ``ta`` and ``tb`` on one graph, ``tb`` started once ``ta`` records."""
    box: dict[str, dict] = {sid: {} for sid in clients}

    def run(sid: str) -> None:
        t0 = time.monotonic()
        try:
            box[sid]["result"] = clients[sid].run(_short(sid), lambda _r: None)
        except SessionError as exc:
            box[sid]["error"] = str(exc)
        box[sid]["t"] = time.monotonic() - t0

    threads = {sid: threading.Thread(target=run, args=(sid,), daemon=True) for sid in clients}
    seen = len(graph.lines)  # the session before this pair recorded too
    threads["ta"].start()
    # B starts once A records (two clients configuring the lifecycle nodes at the same
    # moment is another matter: see the report of this branch).
    deadline = time.monotonic() + 120
    while not any(line.startswith("recording to") for line in graph.lines[seen:]):
        assert time.monotonic() < deadline and "error" not in box["ta"], box
        time.sleep(0.05)
    time.sleep(0.3)
    threads["tb"].start()
    for th in threads.values():
        th.join(timeout=300)
    return box


def _check_one_at_a_time(tmp_path: Path, box: dict[str, dict], recorder_log: str) -> None:
    """A second session while the first records fails at once naming the first; the first
    bag holds only its own session, complete."""
    done = [sid for sid in box if "result" in box[sid]]
    assert len(done) == 1, box
    (winner,) = done
    loser = "tb" if winner == "ta" else "ta"
    err = box[loser]["error"]
    assert f"session {winner} is being recorded" in err and "one session at a time" in err, err
    assert box[loser]["t"] < 30.0, box  # failed at its recorder start, not after a timeout
    assert not (tmp_path / "bags" / loser).exists()

    bag = tmp_path / "bags" / winner
    reader = BagReader(bag)
    assert reader.complete and reader.custom_data["session_end"] == "end"
    assert "nbvs.incomplete" not in reader.custom_data, reader.custom_data
    sessions = {
        json.loads(deserialize(t, d).data)["session_id"]
        for _, t, _, d in reader.messages(Topics.SESSION)
    }
    assert sessions == {winner}
    runs = {deserialize(t, d).run_id for _, t, _, d in reader.messages(Topics.FORCE)}
    assert runs and all(r.startswith(f"{winner}-") for r in runs), runs
    result = box[winner]["result"]
    assert {it["run_id"] for it in result["miic"]["iterations"]} <= runs
    assert result["bag_incomplete"] == []
    assert "superseded" not in recorder_log


def _small_block_config(tmp_path: Path) -> Path:
    cdir = tmp_path / "config"
    shutil.copytree(default_config_dir(), cdir)

    def patch(name: str, **values) -> None:
        path = cdir / f"{name}.yaml"
        doc = yaml.safe_load(path.read_text())
        doc[name]["ros__parameters"].update(values)
        path.write_text(yaml.safe_dump(doc))

    patch("z_piezo_driver", block_samples=16)
    patch("miic_learner", preroll_s=0.1, hold_levels=3, hold_step_s=0.02)
    return cdir


def _gaps_in_bag(reader: BagReader) -> set[tuple[str, str]]:
    """(topic, run) whose blocks in the bag are not one contiguous stream from block 0 to last."""
    seen: dict[tuple[str, str], list] = {}
    for topic, typ, _t, data in reader.messages(sorted(BLOCK_TOPICS)):
        m = deserialize(typ, data)
        seen.setdefault((topic, m.run_id), []).append(
            (m.block_index, m.first_sample_index, len(m.data), m.last)
        )
    bad = set()
    for key, blocks in seen.items():
        nxt_block, nxt_sample = 0, 0
        for b, first, n, _last in blocks:
            if b != nxt_block or first != nxt_sample:
                bad.add(key)
            nxt_block, nxt_sample = b + 1, first + n
        if not blocks[-1][3]:
            bad.add(key)
    runs = {r for _t, r in seen}
    topics = {t for t, _r in seen}
    bad |= {(t, r) for t in topics for r in runs if (t, r) not in seen}
    return bad


@pytest.mark.fault
def test_tiny_blocks_record_without_gaps_or_say_which(tmp_path, ros_context, executor, domain_id):
    node = Node("rec_b16", context=ros_context)
    executor.add_node(node)
    opts = SessionOptions(session_id="b16", max_iterations=1, preroll_s=0.1)
    opts.spec.duration_s = 0.2
    result, error, _log, bag = run_session(
        tmp_path, node, domain_id, opts, config_dir=_small_block_config(tmp_path)
    )
    assert (bag / "metadata.yaml").is_file(), error
    reader = BagReader(bag)
    assert reader.complete
    truth = _gaps_in_bag(reader)
    said = json.loads(reader.custom_data.get("nbvs.incomplete", "[]"))
    said_runs = {
        (line.split(" run ")[0], line.split(" run ")[1].split(":")[0])
        for line in said
        if " run " in line
    }
    assert said_runs == truth, (sorted(said_runs), sorted(truth))
    if result is not None:
        assert result["bag_incomplete"] == said
    info = subprocess.run(
        [NBVS, "bag", "info", "--no-runs", str(bag)], capture_output=True, text=True, timeout=120
    )
    assert info.returncode == 0 and "Traceback" not in info.stderr, info.stderr
    for line in said:
        assert f"  - {line}" in info.stdout
    if said:
        assert "data missing" in info.stdout.splitlines()[0]
