"""The whole NBVS session over DDS, every node in its own process, on an isolated domain, at
the paper's settings (6 s of white noise at 50 kHz, six iterations): the suite's shared
``nbvs demo`` (``demo_run``, one graph start for every test that reads a demo's outputs).

Truths: the paper's Table II (the simulated sample), config/xy_stage.yaml for where the
stage went, and the session's bag read with ``rosbags`` (what went over DDS: the command
streams, the iteration reports, the stage positions).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from nbvs_ros.core.model.rig import TABLE_II_AVERAGE as TRUTH
from nbvs_ros.graph import Topics
from nbvs_ros.launch import default_config_dir

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope="module")
def session(demo_run) -> tuple[dict, dict]:
    """(session summary, what the bag says), the bag read once with rosbags: the first and
    last commanded volts of every run, the iteration reports in order, the stage positions
    (log time, frame, x, y) and each run's first photodiode block's log time."""
    work, result, bag, _report = demo_run
    # The demo stopped its whole graph: no process it started (all run in its work
    # directory) is left.
    left = _processes_in(work)
    assert not left, f"processes left behind: {left}"
    ends: dict[str, list[float]] = {}
    seen: dict = {"ends": ends, "iterations": [], "positions": [], "first_block": {}}
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([Path(bag)], default_typestore=store) as reader:
        for conn, t, raw in reader.messages():
            if conn.topic == Topics.COMMAND:
                m = reader.deserialize(raw, conn.msgtype)
                if m.block_index == 0:
                    ends[m.run_id] = [float(m.data[0]), float("nan")]
                if m.last:
                    ends.setdefault(m.run_id, [float("nan"), 0.0])[1] = float(m.data[-1])
            elif conn.topic == Topics.ITERATION:
                seen["iterations"].append(reader.deserialize(raw, conn.msgtype).iteration)
            elif conn.topic == Topics.STAGE_POSITION:
                m = reader.deserialize(raw, conn.msgtype)
                seen["positions"].append((t, m.header.frame_id, m.point.x, m.point.y))
            elif conn.topic == Topics.PHOTODIODE:
                m = reader.deserialize(raw, conn.msgtype)
                seen["first_block"].setdefault(m.run_id, t)
    return result, seen


def _processes_in(cwd: Path) -> dict[int, str]:
    """pid -> command line of every live process of ours whose working directory is ``cwd``."""
    found: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if (
                entry.stat().st_uid != os.getuid()
                or Path(os.readlink(entry / "cwd")) != cwd.resolve()
            ):
                continue
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        found[int(entry.name)] = cmd.rstrip()
    return found


def test_tracking_by_iteration_5(session):
    result, seen = session
    its = {r["iteration"]: r for r in result["miic"]["iterations"]}
    assert set(range(1, 6)) <= set(its)
    assert min(its[k]["e2_percent"] for k in range(1, 6)) <= 1.0
    assert min(its[k]["einf_percent"] for k in range(1, 6)) <= 3.0
    # Progress went out over DDS while learning, one report per iteration, in order.
    assert seen["iterations"] == sorted(its)


def test_prony_within_3_percent_of_table_ii(session):
    result, _ = session
    p = result["prony"]
    assert result["order"] == 4
    np.testing.assert_allclose(p["J0"], TRUTH.J0_per_Pa, rtol=0.03)
    np.testing.assert_allclose(p["J"], TRUTH.J_per_Pa, rtol=0.03)
    np.testing.assert_allclose(p["tau"], TRUTH.tau_s, rtol=0.03)


def test_moduli_within_half_percent(session):
    result, _ = session
    assert result["instantaneous_modulus_Pa"] == pytest.approx(1 / 1.62e-6, rel=0.005)
    assert result["relaxed_modulus_Pa"] == pytest.approx(1 / 9.11e-6, rel=0.005)


def test_every_run_starts_and_ends_at_zero_volts(session):
    result, seen = session
    ends = seen["ends"]
    runs = [r["run_id"] for r in result["miic"]["iterations"]] + [result["hard_run_id"]]
    assert set(runs) <= set(ends), f"command streams seen: {sorted(ends)}"
    for run_id, (first, last) in ends.items():
        assert first == 0.0 and last == 0.0, f"{run_id}: starts at {first} V, ends at {last} V"


def test_the_stage_position_of_every_run_is_in_the_json_and_the_bag(session):
    """xy_stage put the soft sample under the tip for learning and the hard reference for
    the replay: the session JSON says where (config/xy_stage.yaml), and the bag, read with
    rosbags, has the latched position before each run's first photodiode block."""
    result, seen = session
    cfg = yaml.safe_load((default_config_dir() / "xy_stage.yaml").read_text())
    cfg = cfg["xy_stage"]["ros__parameters"]
    where = {s: {"x_m": cfg[f"{s}_x_m"], "y_m": cfg[f"{s}_y_m"]} for s in ("soft", "hard")}
    assert result["stage"] == where
    positions = seen["positions"]
    assert [(s, x, y) for _t, s, x, y in positions] == [
        (s, where[s]["x_m"], where[s]["y_m"]) for s in ("soft", "hard")
    ]
    runs = [r["run_id"] for r in result["miic"]["iterations"]] + [result["hard_run_id"]]
    for run in runs:
        first = seen["first_block"][run]
        before = [s for t, s, _x, _y in positions if t < first]
        expect = "hard" if run == result["hard_run_id"] else "soft"
        assert before and before[-1] == expect, (run, positions, first)
