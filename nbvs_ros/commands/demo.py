"""``nbvs demo``: launch a graph on a private DDS domain, run one session, stop the graph.

The simulated plant (``--rig sim``) or daq_rig and xy_stage through the real nidaqmx library
against a private ``nbvs sim-daq`` (``--rig nidaqmx-sim``).  Prints Table I/II and builds the
report; ``--json OUT`` writes the summary (:mod:`nbvs_ros.commands.output`).  A failure is
reported (and its JSON written) before the graph is stopped.  ``nbvs calibrate`` runs its
calibration-only session through :func:`launched_session` too.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from ..launch import start_graph, stop_graph
from ..procs import ProcessGroup, allocate_domain_id, default_discovery, interrupt_on_termination
from . import flags, output, rigs

if TYPE_CHECKING:
    from ..io.rig_file import RigDescription
    from ..session.options import SessionOptions


def register(sub: Any) -> None:
    p = sub.add_parser("demo", help="full simulated measurement: launch, measure, report")
    flags.add_session_flags(p)
    p.add_argument(
        "--config-dir",
        type=Path,
        default=None,
        help="params YAML directory (default: config/)",
    )
    p.add_argument(
        "--log",
        type=Path,
        default=None,
        help="node log file (default: <json dir or .>/nbvs-demo-nodes.log)",
    )
    flags.add_rig_file_flag(p)
    p.add_argument(
        "--rig",
        choices=rigs.DEMO_RIGS,
        default="sim",
        help="sim = the simulated plant node; nidaqmx-sim = daq_rig and xy_stage "
        "through the real nidaqmx library against a private `nbvs sim-daq` "
        "(default: sim)",
    )
    p.set_defaults(func=run_demo)


@dataclass(frozen=True)
class LaunchedGraph:
    """What a launched session's graph is (the flags of ``nbvs demo`` / ``nbvs calibrate``).

    ``log``: the node log (default ``<json dir or .>/nbvs-demo-nodes.log``); ``json``: the
    summary (its folder also keeps ``<session id>-params/``, the override params files).
    """

    rig: str = "sim"
    rig_file: Path | None = None
    config_dir: Path | None = None
    log: Path | None = None
    json: Path | None = None
    report: bool = True

    @classmethod
    def of(cls, args: argparse.Namespace, report: bool) -> LaunchedGraph:
        return cls(args.rig, args.rig_file, args.config_dir, args.log, args.json, report)

    def out_dir(self) -> Path:
        return self.json.parent if self.json else Path(".")


def run_demo(args: argparse.Namespace) -> int:
    try:
        request = flags.trajectory_request(args)
        overrides = flags.trajectory_overrides(request, args.config_dir, args.force_preload)
    except ValueError as exc:
        print(f"error: {flags.flag_names(str(exc))}", file=sys.stderr)
        return 2
    setup = LaunchedGraph.of(args, report=not args.no_report)
    return launched_session(flags.session_options(args), setup, overrides)


def launched_session(opts: SessionOptions, setup: LaunchedGraph, overrides: dict[str, dict]) -> int:
    """Launch ``setup``'s graph on a private domain, run ``opts``' session; the exit status.

    ``overrides``: ``{node: {parameter: value}}`` (e.g. the trajectory flags'), over the rig
    file's.
    """
    t0 = time.monotonic()
    try:
        rig = rigs.load_rig(setup.rig_file)
    except ValueError as exc:
        output.fail(output.failed(opts, {}, str(exc), t0), setup.json, str(exc))
        return 2
    log_path = setup.log or setup.out_dir() / "nbvs-demo-nodes.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with log_path.open("w") as log:
        interrupt_on_termination()
        default_discovery()
        try:
            lease = allocate_domain_id()
        except RuntimeError as exc:
            output.fail(output.failed(opts, {}, str(exc), t0), setup.json, str(exc))
            return 2
        with lease:
            print(
                f"nbvs demo: session {opts.session_id}, "
                + (
                    "simulated graph"
                    if setup.rig == "sim"
                    else "daq_rig via nidaqmx + gRPC on a private nbvs sim-daq"
                )
                + f" on DDS domain {lease.domain_id}, node logs in {log_path}",
                flush=True,
            )
            graph = rigs.for_rig_nodes(
                rigs.merge(rig.overrides if rig is not None else {}, overrides), setup.rig
            )
            result = _session(lease.domain_id, opts, setup, graph, _node_log(log), t0)
    if isinstance(result, int):
        return result
    result["wall_time_s"] = time.monotonic() - t0
    if rig is not None:
        result["rig_description"] = _described(rig)
    return output.finish(result, setup.json, setup.report)


def _described(rig: RigDescription) -> dict:
    return {"file": rig.path, **rig.description}


def _node_log(log: IO[str]) -> Callable[[str], None]:
    """The nodes' output goes to ``log``; errors, warnings and tracebacks to stderr too."""
    lock = threading.Lock()

    def sink(line: str) -> None:
        with lock:
            log.write(line + "\n")
            log.flush()
        if "[ERROR]" in line or "[WARN]" in line or "Traceback" in line:
            print(line, file=sys.stderr, flush=True)

    return sink


def _session(
    domain_id: int,
    opts: SessionOptions,
    setup: LaunchedGraph,
    overrides: dict[str, dict],
    sink: Callable[[str], None],
    t0: float,
) -> dict | int:
    """Start the rig and the graph, run the session, stop them; the summary or exit status."""
    # Heavy lazy import (rclpy): `nbvs --help` does not load it.
    from ..session.liveness import process_watch

    board: ProcessGroup | None = None  # the private nbvs sim-daq of --rig nidaqmx-sim
    try:
        nodes = None
        if setup.rig == "nidaqmx-sim":
            board, address = rigs.start_sim_daq(setup.rig_file, sink=sink)
            print(f"nbvs demo: sim-daq listening on {address}", flush=True)
            overrides = rigs.merge(overrides, rigs.daq_overrides(address, "sim"))
            nodes = rigs.DAQ_RIG_NODES
        record_dir = setup.out_dir() / f"{opts.session_id}-params"
        group = start_graph(
            domain_id,
            sim=True,
            config_dir=setup.config_dir,
            sink=sink,
            rig=nodes,
            **rigs.graph_overrides(None, overrides, record_dir),
        )
    except (FileNotFoundError, OSError, ValueError, RuntimeError) as exc:
        _stop_board(board)
        output.fail(output.failed(opts, {}, str(exc), t0), setup.json, str(exc))
        return 2
    except KeyboardInterrupt:
        _stop_board(board)
        output.fail(output.failed(opts, {}, "interrupted", t0), setup.json, "interrupted")
        return 130
    try:
        return output.hosted_session(
            domain_id,
            process_watch(group),
            opts,
            setup.json,
            t0,
            "interrupted; stopping the graph",
        )
    finally:
        try:
            stop_graph(group)
        finally:
            _stop_board(board)


def _stop_board(board: ProcessGroup | None) -> None:
    """Stop the demo's private sim-daq (after the graph: daq_rig ramps to 0 V through it)."""
    if board is not None:
        stop_graph(board, nodes=False)
