#!/usr/bin/env python3
"""Sum the per-test CPU lines of ``NBVS_TEST_CPU=FILE scripts/test`` per module.

Usage: ``scripts/cpu_table.py FILE [--tests N]``.  Prints, per test module, wall seconds,
CPU seconds of the test process and of its reaped children, and their ratio to wall (how
many cores the module keeps busy), sorted by CPU; then the N costliest tests; then totals.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", type=Path)
    ap.add_argument("--tests", type=int, default=20, help="costliest tests to list")
    args = ap.parse_args(argv)
    try:
        lines = [json.loads(ln) for ln in args.file.read_text().splitlines() if ln.strip()]
    except (OSError, ValueError) as exc:
        print(f"error: cannot read {args.file}: {exc}", file=sys.stderr)
        return 2
    mods: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    tests: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    for ln in lines:
        for key, table in ((ln["test"].split("::", 1)[0], mods), (ln["test"], tests)):
            row = table[key]
            row[0] += ln["wall_s"]
            row[1] += ln["cpu_self_s"]
            row[2] += ln["cpu_children_s"]

    def show(table: dict[str, list[float]], n: int) -> None:
        ranked = sorted(table.items(), key=lambda kv: -(kv[1][1] + kv[1][2]))[:n]
        print(f"{'wall_s':>8} {'self_s':>8} {'kids_s':>8} {'cores':>6}  name")
        for name, (wall, me, kids) in ranked:
            cores = (me + kids) / wall if wall > 0 else 0.0
            print(f"{wall:8.1f} {me:8.1f} {kids:8.1f} {cores:6.2f}  {name}")

    show(mods, len(mods))
    print()
    show(tests, args.tests)
    wall = sum(r[0] for r in mods.values())
    me = sum(r[1] for r in mods.values())
    kids = sum(r[2] for r in mods.values())
    print(f"\ntotal: wall {wall:.0f} s, CPU {me:.0f} s in test processes", end="")
    print(f" + {kids:.0f} s in children")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
