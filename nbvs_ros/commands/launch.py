"""``nbvs launch [--sim | --rig RIG]``: start the node graph as separate processes.

The graph is supervised until Ctrl-C (exit status 0) or until a node dies (exit status 1):
then its death is latched on /nbvs/graph/events (a running ``nbvs measure`` names the node
at once, :class:`~nbvs_ros.session.liveness.DeathAnnouncer`) and all nodes are stopped.
Everything started discovers on this host only unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is
set (e.g. ``SUBNET`` for a rig on several machines).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..launch import default_config_dir, start_graph, stop_graph, supervise
from ..procs import interrupt_on_termination
from . import argtypes, flags, rigs


def register(sub: Any) -> None:
    p = sub.add_parser("launch", help="start the node graph as separate processes")
    p.add_argument(
        "--rig",
        choices=rigs.LAUNCH_RIGS,
        default=None,
        help="the rig side: sim = the simulated plant and stage; nidaqmx = daq_rig and "
        "xy_stage through NI-DAQmx (default: the graph only, rig nodes started by hand)",
    )
    p.add_argument("--sim", action="store_true", help="the same as --rig sim")
    p.add_argument(
        "--grpc-address",
        default=None,
        metavar="HOST:PORT",
        help="with --rig nidaqmx: the NI gRPC Device Server (daq_rig and xy_stage "
        "grpc_address); default: the params files' (empty = the local NI-DAQmx driver)",
    )
    p.add_argument("--config-dir", type=Path, default=None, help="params YAML directory")
    p.add_argument(
        "--domain-id",
        type=argtypes.domain_id,
        default=None,
        help="DDS domain 0..232 (default: $ROS_DOMAIN_ID or 0)",
    )
    flags.add_rig_file_flag(p)
    p.set_defaults(func=run_launch)


def _banner(which: str | None, domain: int, cdir: Path, grpc_address: str | None) -> str:
    """The first line of ``nbvs launch``: domain, params and the rig."""
    if which == "nidaqmx":
        via = (
            f"the gRPC device server {grpc_address}"
            if grpc_address
            else "daq_rig's grpc_address (empty: the local driver)"
        )
        rig = f" (NI-DAQmx rig via {via})"
    else:
        rig = " (simulated plant)" if which == "sim" else ""
    return f"nbvs launch: domain {domain}, params from {cdir}{rig}"


def run_launch(args: argparse.Namespace) -> int:
    interrupt_on_termination()
    try:
        which = rigs.launch_rig(args)
        domain = args.domain_id if args.domain_id is not None else flags.env_domain()
        cdir = args.config_dir or default_config_dir()
        kwargs = rigs.graph_overrides(rigs.load_rig(args.rig_file), {}, None)
        nodes = None
        if which == "nidaqmx":
            nodes = rigs.DAQ_RIG_NODES
            extra = rigs.daq_overrides(args.grpc_address, rigs.config_stage_backend(cdir))
            if extra:
                kwargs = {"overrides": extra}
        print(_banner(which, domain, cdir, args.grpc_address))
        group = start_graph(
            domain,
            sim=which == "sim",
            config_dir=cdir,
            sink=lambda line: print(line, flush=True),
            rig=nodes,
            **kwargs,
        )
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        announcer = _announcer(domain)
        try:
            why = supervise(group, on_death=announcer.announce if announcer else None)
            print(f"nbvs launch: {why}; stopping all nodes", flush=True)
        finally:
            if announcer is not None:
                announcer.close()
    finally:
        codes = stop_graph(group)
    print("nbvs launch: stopped " + ", ".join(f"{k} ({v})" for k, v in codes.items()))
    return 0 if why == "interrupted" else 1


def _announcer(domain: int) -> Any:
    """The launcher's DeathAnnouncer on ``domain``, or None (with a warning) without rclpy."""
    try:
        # Heavy lazy import (rclpy), and optional here: supervision must not depend on it.
        from ..session.liveness import DeathAnnouncer

        return DeathAnnouncer(domain)
    except Exception as exc:  # noqa: BLE001 - supervision must not depend on it
        print(f"nbvs launch: warning: cannot announce node deaths ({exc})", flush=True)
        return None
