"""``nbvs measure``: one session against a graph that is already running.

A real rig's nodes started by ``nbvs launch`` or by hand with ``ros2 run``, on
``ROS_DOMAIN_ID`` of the environment; discovery stays on this host unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set.  The node that dies mid-session is named
(:func:`~nbvs_ros.session.liveness.graph_watch`).  Output as for ``nbvs demo``
(:mod:`nbvs_ros.commands.output`).  ``nbvs calibrate --running`` runs through
:func:`running_session` too.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..procs import default_discovery, interrupt_on_termination
from . import flags, output

if TYPE_CHECKING:
    from ..session.options import SessionOptions


def register(sub: Any) -> None:
    p = sub.add_parser("measure", help="one session against an already running graph")
    flags.add_session_flags(p)
    p.add_argument(
        "--no-record",
        action="store_true",
        help="the graph has no recorder: measure without a bag (default: wait for it)",
    )
    p.set_defaults(func=run_measure)


def run_measure(args: argparse.Namespace) -> int:
    return running_session(flags.session_options(args), args.json, not args.no_report)


def running_session(opts: SessionOptions, json_path: Path | None, report: bool) -> int:
    """Run ``opts``' session on the graph running on ``ROS_DOMAIN_ID``; the exit status.

    A bad ``ROS_DOMAIN_ID`` is one line and exit status 2, before anything is contacted.
    """
    # Heavy lazy import (rclpy): `nbvs --help` does not load it.
    from ..session.liveness import graph_watch

    interrupt_on_termination()
    default_discovery()
    try:
        domain = flags.env_domain()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"nbvs measure: session {opts.session_id} on DDS domain {domain}", flush=True)
    t0 = time.monotonic()
    holder: dict[str, Any] = {}
    result = output.hosted_session(
        domain,
        graph_watch(holder),
        opts,
        json_path,
        t0,
        "interrupted; the session's goals were cancelled",
        holder=holder,
    )
    if isinstance(result, int):
        return result
    result["wall_time_s"] = time.monotonic() - t0
    return output.finish(result, json_path, report)
