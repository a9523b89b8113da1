"""The id validator and the output-path confinement (ROS-free)."""

from __future__ import annotations

from pathlib import Path

import pytest

from nbvs_ros.ids import (
    MAX_ID_LEN,
    InvalidIdError,
    check_id,
    check_session_id,
    confined,
    sanitize_id,
)

GOOD = ["s20261214T014500", "kill-z_piezo_driver", "a", "run.1-it03-soft", "A" * MAX_ID_LEN]
BAD = [
    "",
    "/tmp/x",
    "../../x",
    "..",
    ".",
    ".hidden",
    "-rf",
    "a/b",
    "a b",
    "a..b",
    "x\n",
    "é",
    "A" * (MAX_ID_LEN + 1),
    "C:\\x",
]


@pytest.mark.parametrize("value", GOOD)
def test_safe_ids_are_single_path_components(value, tmp_path):
    assert check_id(value, "run id") == value
    # independent truth: the id names exactly one entry directly inside the root
    (tmp_path / value).mkdir()
    assert [p.name for p in tmp_path.iterdir()] == [value]


@pytest.mark.parametrize("value", BAD)
def test_unsafe_ids_are_refused_in_one_line(value):
    with pytest.raises(InvalidIdError) as info:
        check_id(value, "session id")
    text = str(info.value)
    assert text.startswith("session id ") and "\n" not in text and "letters, digits" in text


def test_session_ids_leave_room_for_run_suffixes():
    check_session_id("s" * 100)
    with pytest.raises(InvalidIdError, match="at most 100"):
        check_session_id("s" * 101)


@pytest.mark.parametrize("text", ["../../tmp/evil", "/etc/passwd", "..", "my bag (copy)"])
def test_sanitized_ids_are_safe(text):
    assert check_id(sanitize_id(text), "id")


def test_confined_paths_stay_inside_their_root(tmp_path):
    root = tmp_path / "reports"
    assert confined(root, "s1") == (root / "s1").resolve()
    for parts in (("..",), ("../../tmp/evil",), ("/tmp/evil",), ("a", "../../b")):
        with pytest.raises(InvalidIdError, match="leaves"):
            confined(root, *parts)
    assert not Path(tmp_path / "tmp").exists()
