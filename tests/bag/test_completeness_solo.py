"""Solo block topics (a calibration's thermal record) and the latched outputs a bag must hold,
by the session's start options; no DDS.

Truths: the session kinds of issue 14 written out by hand - a calibration-only session
(``nbvs calibrate``) records a thermal run on ``/nbvs/calibration/thermal`` and latched rig
parameters and calibration result, nothing of a trajectory or an estimate; a session with
``--calibrate`` has both kinds of runs, each on its own topics.
"""

from __future__ import annotations

from nbvs_ros.bag.cdr import SignalBlockInfo
from nbvs_ros.bag.completeness import Completeness
from nbvs_ros.graph import BLOCK_TOPICS, Topics
from nbvs_ros.nodes.recorder import EXPECTED_LATCHED, SOLO_BLOCK_TOPICS, expected_latched

RUN_TOPICS = (Topics.COMMAND, Topics.PHOTODIODE, Topics.DEFLECTION, Topics.FORCE)


def _info(run: str, index: int, first: int, n: int, last: bool) -> SignalBlockInfo:
    return SignalBlockInfo(run, "photodiode", "V", "free", first, 0, 0, 50e3, index, last, n)


def _run(c: Completeness, topic: str, run: str, blocks: int = 3, n: int = 100, drop_last=False):
    for i in range(blocks):
        if drop_last and i == blocks - 1:
            break
        c.block(topic, _info(run, i, i * n, n, i == blocks - 1))


def _ended(summary: dict | None = None) -> dict:
    return {"ok": True, "session_id": "s", **(summary or {})}


def test_a_calibration_only_bag_is_complete_with_its_thermal_run_alone() -> None:
    expected = expected_latched({"calibrate_only": True})
    assert set(expected) == {Topics.RIG, Topics.CAL_RESULT}
    c = Completeness(BLOCK_TOPICS, expected, SOLO_BLOCK_TOPICS)
    _run(c, Topics.CAL_THERMAL, "cal-thermal")
    for t in (Topics.RIG, Topics.CAL_RESULT, Topics.CAL_FORCE_CURVE, Topics.SESSION):
        c.message(t)
    assert c.awaited(_ended()) == []
    # no trajectory, learned input, spectrum or Prony fit expected; the thermal run is whole
    assert c.problems(_ended()) == []


def test_a_calibration_only_bag_names_a_cut_thermal_run_and_a_missing_result() -> None:
    c = Completeness(BLOCK_TOPICS, expected_latched({"calibrate_only": True}), SOLO_BLOCK_TOPICS)
    _run(c, Topics.CAL_THERMAL, "cal-thermal", drop_last=True)
    c.message(Topics.RIG)
    assert sorted(c.problems(_ended())) == sorted(
        [
            f"{Topics.CAL_THERMAL} run cal-thermal: no last block (after block 1)",
            f"{Topics.CAL_RESULT}: no message",
        ]
    )


def test_thermal_and_session_runs_are_each_expected_on_their_own_topics() -> None:
    expected = expected_latched({"calibrate": True})
    assert set(expected) == {*EXPECTED_LATCHED, Topics.CAL_RESULT}
    c = Completeness(BLOCK_TOPICS, expected, SOLO_BLOCK_TOPICS)
    _run(c, Topics.CAL_THERMAL, "s-thermal")
    for topic in RUN_TOPICS:
        _run(c, topic, "s-it1-soft")
        _run(c, topic, "s-replay-hard")
    for t in expected:
        c.message(t)
    summary = _ended({"miic": {"iterations": [{"run_id": "s-it1-soft"}]}})
    summary["hard_run_id"] = "s-replay-hard"
    assert c.awaited(summary) == []
    # the thermal run is not missing on /nbvs/piezo/command etc., nor the runs on the
    # calibration's thermal topic
    assert c.problems(summary) == []


def test_a_session_run_missing_on_a_run_topic_is_still_named_with_a_thermal_run_around() -> None:
    c = Completeness(BLOCK_TOPICS, expected_latched({"calibrate": True}), SOLO_BLOCK_TOPICS)
    _run(c, Topics.CAL_THERMAL, "s-thermal")
    for topic in RUN_TOPICS:
        if topic != Topics.FORCE:
            _run(c, topic, "s-it1-soft")
    _run(c, Topics.FORCE, "s-other")
    probs = c.problems(None, latched=False)
    assert probs == [f"{Topics.FORCE} run s-it1-soft: not recorded"] + [
        f"{t} run s-other: not recorded" for t in sorted(RUN_TOPICS) if t != Topics.FORCE
    ], probs


def test_a_summary_run_without_any_block_is_named() -> None:
    c = Completeness(BLOCK_TOPICS, (), SOLO_BLOCK_TOPICS)
    _run(c, Topics.CAL_THERMAL, "s-thermal")
    assert c.problems(_ended({"hard_run_id": "s-hard"})) == ["run s-hard: no blocks recorded"]


def test_expected_latched_by_hostile_start_options() -> None:
    # the start event comes from any client over the graph: only a real True counts
    for options in (None, "calibrate_only", 7, [], {"calibrate_only": "yes"}, {"calibrate": 1}):
        assert expected_latched(options) == EXPECTED_LATCHED, options
    assert Topics.CAL_RESULT in expected_latched({"calibrate": True, "calibrate_only": False})
    only = expected_latched({"calibrate_only": True, "calibrate": True})
    assert Topics.TRAJECTORY not in only and Topics.PRONY not in only
