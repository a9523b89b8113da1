"""The bag_analysis node on crafted bags: it exits promptly, never hangs on a swallowed
exception; a bag it cannot use gives one error line and exit status 1."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from nbvs_ros.launch import node_executable
from nbvs_ros.procs import ros_env
from tests.helpers.session_bag import write_session_bag

pytestmark = [pytest.mark.ros, pytest.mark.fault]
TIMEOUT_S = 60.0


def _truncate(bag: Path) -> None:
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])


def _garbage(bag: Path) -> None:
    next(bag.glob("*.mcap")).write_bytes(os.urandom(5000))


def _meta(pattern: str, repl: str):
    def craft(bag: Path) -> None:
        meta = bag / "metadata.yaml"
        text, n = re.subn(pattern, repl, meta.read_text(), count=1, flags=re.S)
        assert n == 1
        meta.write_text(text)

    return craft


# (craft, expected exit status, text of the one error line / of the warning)
CASES = {
    "truncated_mcap": (_truncate, 1, "no /nbvs/rig_parameters"),
    "garbage_mcap": (_garbage, 1, "is not an MCAP file"),
    # wrong types in metadata.yaml: ignored with a warning, the MCAP file is read directly
    "topics_not_a_list": (
        _meta(r"topics_with_message_count:.*?(?=\n  [a-z_]+:)", "topics_with_message_count: 5"),
        0,
        "topics_with_message_count is a int",
    ),
    "file_paths_not_a_list": (
        _meta(r"relative_file_paths:\n(    - .*?\n)+", "relative_file_paths: 7\n"),
        0,
        "relative_file_paths is a int",
    ),
}


def _run(bag: Path, domain_id: int) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    out = subprocess.run(
        [node_executable("bag_analysis"), "--ros-args", "-p", f"bag_path:={bag}"],
        env=ros_env(domain_id),
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    return out, time.monotonic() - t0


@pytest.fixture(scope="module")
def good_bag(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp("crafted") / "good"
    write_session_bag(bag, "good-1")
    return bag


@pytest.mark.parametrize("case", sorted(CASES))
def test_crafted_bag_ends_the_node_promptly(good_bag, tmp_path, domain_id, case):
    craft, status, text = CASES[case]
    bag = tmp_path / case
    shutil.copytree(good_bag, bag)
    craft(bag)
    out, _ = _run(bag, domain_id)
    log = out.stdout + out.stderr
    assert "never retrieved" not in log and "Traceback" not in log, log[-2000:]
    assert out.returncode == status, log[-2000:]
    errors = [ln for ln in log.splitlines() if "[ERROR]" in ln]
    if status:
        assert len(errors) == 1 and "re-analysis failed" in errors[0] and text in errors[0], log
    else:
        assert not errors and text in log, log[-2000:]
        assert "good-1: order 2" in log  # analysed from the MCAP file


def test_rig_parameters_that_are_not_an_object_give_one_error_line(tmp_path, domain_id):
    bag = tmp_path / "params"
    write_session_bag(bag, "params-1", parameters_json="[1, 2]")
    out, _ = _run(bag, domain_id)
    log = out.stdout + out.stderr
    assert "never retrieved" not in log and "Traceback" not in log, log[-2000:]
    assert out.returncode == 1, log[-2000:]
    errors = [ln for ln in log.splitlines() if "[ERROR]" in ln]
    assert len(errors) == 1 and "parameters_json is not a JSON object" in errors[0], log
