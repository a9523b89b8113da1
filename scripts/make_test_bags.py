#!/usr/bin/env python
"""Record the small session bags checked in under ``tests/fixtures/bags/``.

The tests that only *read* a recorded session (``tests/bag/test_session_bag.py``) read
these instead of starting a graph.  (The report's browser test reads the suite's shared
``nbvs demo`` report instead: that demo runs anyway, a report of a fixture bag would cost
~45 s more.)  Each bag is
recorded by the project's own graph: ``nbvs demo`` (every node in its own process over DDS,
the recorder node writing the MCAP bag), run here with short, low-rate settings so that the
whole folder stays at a few MB.  Tests of how the *live* graph records stay live
(``tests/bag/test_recorded_sessions.py``).

Bags (each ``<name>/`` is the bag directory as the recorder wrote it, ``<name>.json`` the
session summary ``nbvs demo --json`` wrote, its ``bag`` path made relative):

``short-session``
    A complete session on the simulated rig: white noise, 1 s at 5 kHz, band 1 kHz, five
    MIIC iterations (the learner's stall rule off, so all five run), the hard-reference
    replay and the estimate.  About 2.7 MB.

Every bag is deterministic in what it is recorded from: the trajectory's noise seed
(``--seed 0``) and the simulated plant's noise seed (``sim_plant`` ``seed: 0``) are set here,
not taken from defaults; only log times (and so the split of messages into chunks) differ from
one recording to the next.

Regenerate (from the repository root, with the project installed, ~1-3 min)::

    python scripts/make_test_bags.py            # all bags
    python scripts/make_test_bags.py --check    # only print what is there and its size

Regenerate after a change of the bag format, of a recorded message type, or of the
session's topics; the tests assert against independent truths (rosbags, the config's
values), not against numbers copied from these files, so a change of the analysis alone
needs no new bags.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures" / "bags"
CONFIG = ROOT / "config"
NBVS = str(Path(sys.executable).parent / "nbvs")
#: The whole folder must stay below this (B): it is in every clone (tests/bag/test_session_bag.py
#: checks it too).
MAX_FOLDER_BYTES = 3 * 1024 * 1024


@dataclass(frozen=True)
class FixtureBag:
    """One checked-in bag: the ``nbvs demo`` flags and the params-file changes it takes."""

    name: str
    flags: tuple[str, ...]
    #: ``{node: {parameter: value}}`` patched into a copy of ``config/`` for the recording.
    params: dict[str, dict[str, object]]


BAGS: tuple[FixtureBag, ...] = (
    FixtureBag(
        "short-session",
        (
            "--iterations",
            "5",
            "--duration",
            "1",
            "--sample-rate",
            "5000",
            "--cutoff",
            "1000",
            "--seed",
            "0",
        ),
        # every one of the five iterations runs (no stop on a stalled E2); the plant's noise
        # seeded
        {"miic_learner": {"min_relative_improvement": 0.0}, "sim_plant": {"seed": 0}},
    ),
)


def folder_bytes(path: Path) -> int:
    """Total size (B) of the files below ``path``."""
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def patched_config(work: Path, params: dict[str, dict[str, object]]) -> Path:
    """A copy of ``config/`` in ``work`` with ``params`` set in the nodes' files."""
    cdir = work / "config"
    shutil.copytree(CONFIG, cdir)
    for node, values in params.items():
        path = cdir / f"{node}.yaml"
        doc = yaml.safe_load(path.read_text())
        doc[node]["ros__parameters"].update(values)
        path.write_text(yaml.safe_dump(doc))
    return cdir


def record(bag: FixtureBag, out: Path) -> Path:
    """Record ``bag`` with ``nbvs demo`` in a scratch directory; copy it to ``out``.

    Returns the bag directory written below ``out``.  When the demo fails: RuntimeError
    (one line naming its error and the scratch directory, kept with the node log).
    """
    work = Path(tempfile.mkdtemp(prefix=f"nbvs-fixture-{bag.name}-"))
    summary = work / "session.json"
    argv = [
        NBVS,
        "demo",
        "--session-id",
        bag.name,
        "--json",
        str(summary),
        "--no-report",
        "--config-dir",
        str(patched_config(work, bag.params)),
        *bag.flags,
    ]
    done = subprocess.run(argv, cwd=work, capture_output=True, text=True, timeout=900)
    if done.returncode != 0:
        errors = [ln for ln in done.stderr.splitlines() if ln.startswith("error:")]
        why = errors[-1] if errors else f"exit status {done.returncode}"
        raise RuntimeError(
            f"nbvs demo for {bag.name} failed ({why}); its node log is "
            f"{work / 'nbvs-demo-nodes.log'}"
        )
    result = json.loads(summary.read_text())
    dest = out / bag.name
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(Path(result["bag"]), dest)
    result["bag"] = bag.name  # relative to the fixture folder, not the scratch directory
    (out / f"{bag.name}.json").write_text(json.dumps(result, indent=2) + "\n")
    shutil.rmtree(work)
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true", help="only list the bags and their sizes")
    args = p.parse_args(argv)
    FIXTURES.mkdir(parents=True, exist_ok=True)
    if not args.check:
        for bag in BAGS:
            try:
                dest = record(bag, FIXTURES)
            except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 1
            print(f"recorded {dest.relative_to(ROOT)} ({folder_bytes(dest) / 1e6:.2f} MB)")
    for bag in BAGS:
        path = FIXTURES / bag.name
        size = f"{folder_bytes(path) / 1e6:.2f} MB" if path.is_dir() else "missing"
        print(f"{bag.name}: {size}")
    total = folder_bytes(FIXTURES)
    print(f"tests/fixtures/bags: {total / 1e6:.2f} MB in all")
    if total > MAX_FOLDER_BYTES:
        print(
            f"error: tests/fixtures/bags is {total / 1e6:.2f} MB, over the "
            f"{MAX_FOLDER_BYTES / 1e6:.1f} MB budget; shorten the recordings in BAGS",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
