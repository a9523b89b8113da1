"""The recorded session bags checked in under ``tests/fixtures/bags/`` (made by
``scripts/make_test_bags.py``, which says what each one is and how to regenerate it).

The checked-in files are read only: a test that writes next to a bag (a report, a cut
copy) works on :func:`copy_bag` in its own temporary directory.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

FIXTURE_BAGS = Path(__file__).resolve().parents[1] / "fixtures" / "bags"
#: A complete short session (5 kHz, 1 s, five iterations) recorded by ``nbvs demo``.
SHORT_SESSION = "short-session"


def fixture_bag_names() -> list[str]:
    """Names of every checked-in bag (a directory with a metadata.yaml)."""
    return sorted(m.parent.name for m in FIXTURE_BAGS.glob("*/metadata.yaml"))


def fixture_bag(name: str = SHORT_SESSION) -> tuple[Path, dict]:
    """(bag directory, session summary ``nbvs demo --json`` wrote) of checked-in bag ``name``."""
    bag = FIXTURE_BAGS / name
    summary = FIXTURE_BAGS / f"{name}.json"
    if not (bag / "metadata.yaml").is_file() or not summary.is_file():
        pytest.fail(f"fixture bag {bag} is missing; run scripts/make_test_bags.py")
    return bag, json.loads(summary.read_text())


def copy_bag(dest: Path, name: str = SHORT_SESSION) -> Path:
    """A writable copy of checked-in bag ``name`` at ``dest/<name>``."""
    bag, _ = fixture_bag(name)
    return Path(shutil.copytree(bag, Path(dest) / name))
