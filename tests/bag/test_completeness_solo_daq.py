"""Completeness of a solo-topic run (the daq branch's cases)."""

from __future__ import annotations

from nbvs_ros.bag.cdr import SignalBlockInfo
from nbvs_ros.bag.completeness import Completeness

THERMAL = "/nbvs/calibration/thermal"


def _info(run: str, k: int, n: int, last: bool) -> SignalBlockInfo:
    return SignalBlockInfo(run, "photodiode", "V", "", k * n, 0, 2 * n, 250e3, k, last, n)


def test_a_complete_solo_run_alone_is_not_reported_missing():
    c = Completeness([THERMAL, "/nbvs/raw/photodiode"], [], solo_topics=[THERMAL])
    for k in range(2):
        c.block(THERMAL, _info("s-thermal", k, 100, k == 1))
    assert c.problems() == []


def test_a_solo_run_with_a_gap_is_reported_and_a_run_with_no_blocks_still_is():
    c = Completeness([THERMAL], [], solo_topics=[THERMAL])
    c.block(THERMAL, _info("s-thermal", 0, 100, False))
    c.block(THERMAL, _info("s-thermal", 2, 100, True))
    (line,) = c.problems()
    assert line.startswith(f"{THERMAL} run s-thermal: 1 gap(s), 1 blocks / 100 samples lost")
    # a run the summary names, recorded on no topic at all
    assert "run r1: no blocks recorded" in c.problems({"hard_run_id": "r1"})
