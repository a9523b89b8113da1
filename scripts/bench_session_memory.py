#!/usr/bin/env python3
"""Memory of the node processes over repeated sessions (a benchmark, not a test).

Starts the simulated graph on a private DDS domain, runs ``nbvs measure`` N times against it
and prints each node's resident set size (VmRSS from /proc/<pid>/status, MB) after every
session, then the growth per session over the second half (a plateau reads ~0).

    .venv/bin/python scripts/bench_session_memory.py --sessions 8 --iterations 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from nbvs_ros.launch import start_graph  # noqa: E402
from nbvs_ros.procs import allocate_domain_id, ros_env  # noqa: E402


def rss_mb(pid: int) -> float:
    """VmRSS of ``pid`` (MB); the node's own process (the wheels' re-exec keeps the pid)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sessions", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=3, help="MIIC iterations per session")
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="nbvs-bench-mem-"))
    nbvs = str(Path(sys.executable).parent / "nbvs")
    with allocate_domain_id() as lease:
        env = ros_env(lease.domain_id)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
        lines: list[str] = []
        group = start_graph(lease.domain_id, sim=True, sink=lines.append, cwd=work)
        try:
            names = [c.name for c in group.children]
            table: list[list[float]] = []
            print(f"domain {lease.domain_id}, bags in {work}", flush=True)
            print("session " + "".join(f"{n[:14]:>15}" for n in names) + "    wall s")
            time.sleep(5.0)
            table.append([rss_mb(c.popen.pid) for c in group.children])
            print(f"{'start':>7} " + "".join(f"{v:15.1f}" for v in table[-1]), flush=True)
            for k in range(args.sessions):
                t0 = time.monotonic()
                out = subprocess.run(
                    [nbvs, "measure", "--no-report", "--iterations", str(args.iterations)]
                    + ["--session-id", f"mem{k:02d}"],
                    cwd=work,
                    env=env,
                    capture_output=True,
                    text=True,
                    timeout=900,
                )
                if out.returncode != 0:
                    print(out.stdout[-2000:] + out.stderr[-2000:], file=sys.stderr)
                    return 1
                time.sleep(1.0)
                table.append([rss_mb(c.popen.pid) for c in group.children])
                print(
                    f"{k + 1:>7} "
                    + "".join(f"{v:15.1f}" for v in table[-1])
                    + f"{time.monotonic() - t0:10.1f}",
                    flush=True,
                )
            half = max(1, len(table) // 2)
            span = len(table) - 1 - half
            if span > 0:
                growth = [(table[-1][i] - table[half][i]) / span for i in range(len(names))]
                print("MB/sess " + "".join(f"{g:15.2f}" for g in growth) + "   (second half)")
        finally:
            group.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
