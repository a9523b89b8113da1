"""``nbvs launch``, ``nbvs demo`` and ``nbvs measure``: the node graph and whole sessions.

* ``launch [--sim]``: start the graph as separate processes and supervise it until Ctrl-C or
  until a node dies (then all are stopped; exit status 1).
* ``demo``: launch the simulated graph on a private DDS domain, run one session, print
  Table I/II, stop the graph.  ``--json OUT`` writes the summary.
* ``measure``: the same session against a graph that is already running (a real rig's nodes
  started by hand with ``ros2 run``), on ``ROS_DOMAIN_ID`` of the environment.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import sys
import threading
import time
from pathlib import Path

from ..launch import default_config_dir, start_graph, supervise
from ..procs import ProcessGroup, allocate_domain_id, interrupt_on_termination
from . import argtypes


def register(sub) -> None:
    p = sub.add_parser("launch", help="start the node graph as separate processes")
    p.add_argument("--sim", action="store_true", help="include the simulated plant")
    p.add_argument("--config-dir", type=Path, default=None, help="params YAML directory")
    p.add_argument(
        "--domain-id",
        type=argtypes.domain_id,
        default=None,
        help="DDS domain 0..232 (default: $ROS_DOMAIN_ID or 0)",
    )
    p.set_defaults(func=run_launch)

    for name, helptext in (
        ("demo", "full simulated measurement: launch, measure, report"),
        ("measure", "one session against an already running graph"),
    ):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--json", type=Path, default=None, help="write the session summary")
        p.add_argument(
            "--iterations", type=argtypes.iterations, default=6, help="max MIIC iterations (1..100)"
        )
        p.add_argument(
            "--target-e2",
            type=argtypes.target_e2_percent,
            default=0.0,
            help="stop learning below this E2 (0..100 %%); 0 = until it stalls",
        )
        p.add_argument(
            "--order", type=argtypes.prony_order, default=4, help="Prony order (0..12, 0 = BIC)"
        )
        p.add_argument("--method", choices=("joint", "paper"), default="joint")
        p.add_argument(
            "--seed", type=argtypes.seed, default=0, help="trajectory seed (0..4294967295)"
        )
        p.add_argument(
            "--session-id",
            type=argtypes.session_id,
            default=None,
            help="bag and report folder name (letters, digits, '.', '_', '-')",
        )
        p.add_argument("--no-report", action="store_true", help="skip the HTML report at the end")
        if name == "measure":
            p.add_argument(
                "--no-record",
                action="store_true",
                help="the graph has no recorder: measure without a bag (default: wait for it)",
            )
        if name == "demo":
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
        p.set_defaults(func=run_demo if name == "demo" else run_measure)


def _env_domain() -> int:
    text = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    if not text.isdigit() or int(text) > 232:
        raise ValueError(
            f"ROS_DOMAIN_ID={text!r} is not a DDS domain id (0..232); fix the environment variable"
        )
    return int(text)


def _session_id() -> str:
    return dt.datetime.now(dt.UTC).strftime("s%Y%m%dT%H%M%S")


def run_launch(args: argparse.Namespace) -> int:
    interrupt_on_termination()
    try:
        domain = args.domain_id if args.domain_id is not None else _env_domain()
        cdir = args.config_dir or default_config_dir()
        print(
            f"nbvs launch: domain {domain}, params from {cdir}"
            + (" (simulated plant)" if args.sim else "")
        )
        group = start_graph(
            domain, sim=args.sim, config_dir=cdir, sink=lambda line: print(line, flush=True)
        )
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        why = supervise(group)
        print(f"nbvs launch: {why}; stopping all nodes", flush=True)
    finally:
        codes = group.stop()
    print("nbvs launch: stopped " + ", ".join(f"{k} ({v})" for k, v in codes.items()))
    return 0 if why == "interrupted" else 1


def _options(args: argparse.Namespace):
    from nbvs_msgs.msg import TrajectorySpec

    from ..session import SessionOptions

    spec = TrajectorySpec()
    spec.seed = args.seed
    return SessionOptions(
        session_id=args.session_id or _session_id(),
        spec=spec,
        max_iterations=args.iterations,
        target_e2_percent=args.target_e2,
        order=args.order,
        method=args.method,
        record=not getattr(args, "no_record", False),
    )


def _print_report(r) -> None:
    print(
        f"  iteration {r.iteration}: E2 {r.e2_percent:7.3f} %   Einf {r.einf_percent:7.3f} %"
        f"   (AC part {r.e2_ac_percent:.2f} / {r.einf_ac_percent:.2f} %), guarded "
        f"{r.guarded_noise_bins + r.guarded_clipped_bins} bins",
        flush=True,
    )


def _client_session(domain_id: int, check_alive, opts, holder: dict | None = None):
    """Run the session from an in-process rclpy node on ``domain_id``; return the summary.

    ``holder['node']`` is set to the client node (for liveness checks that query the graph).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.node import Node

    from ..session import SessionClient

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = Node("nbvs_session", context=ctx)
    if holder is not None:
        holder["node"] = node
    ex = MultiThreadedExecutor(num_threads=4, context=ctx)
    ex.add_node(node)
    threading.Thread(target=ex.spin, daemon=True).start()
    try:
        client = SessionClient(node, check_alive, say=lambda s: print(s, flush=True))
        return client.run(opts, _print_report)
    finally:
        ex.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def _finish(result: dict, json_path: Path | None, report: bool = True) -> None:
    from ..session import format_tables

    print(format_tables(result))
    print(
        f"\nsession {result['session_id']} done in {result['wall_time_s']:.1f} s"
        + (f"; bag {result['bag']}" if result.get("bag") else "")
    )
    if report and result.get("bag"):
        from .report import session_report

        t0 = time.monotonic()
        try:
            page = session_report(Path(result["bag"]))
            result["report"] = str(page)
            print(f"report: {page} ({time.monotonic() - t0:.1f} s)")
        except Exception as exc:  # noqa: BLE001 - the measurement is done; say why no report
            print(f"warning: no report ({exc}); run `nbvs report {result['bag']}`", file=sys.stderr)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(result, indent=2) + "\n")
        print(f"summary written to {json_path}")


def run_demo(args: argparse.Namespace) -> int:
    from ..session import SessionError

    t0 = time.monotonic()
    opts = _options(args)
    log_path = args.log or (args.json.parent if args.json else Path(".")) / "nbvs-demo-nodes.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    log = log_path.open("w")
    lock = threading.Lock()

    def sink(line: str) -> None:
        with lock:
            log.write(line + "\n")
            log.flush()
        if "[ERROR]" in line or "[WARN]" in line or "Traceback" in line:
            print(line, file=sys.stderr, flush=True)

    interrupt_on_termination()
    try:
        lease = allocate_domain_id()
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with lease:
        print(
            f"nbvs demo: session {opts.session_id}, simulated graph on DDS domain "
            f"{lease.domain_id}, node logs in {log_path}",
            flush=True,
        )
        try:
            group = start_graph(lease.domain_id, sim=True, config_dir=args.config_dir, sink=sink)
        except (FileNotFoundError, OSError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            log.close()
            return 2
        try:
            result = _client_session(lease.domain_id, _process_watch(group), opts)
        except SessionError as exc:
            print(f"error: session failed: {exc}", file=sys.stderr, flush=True)
            return 1
        except KeyboardInterrupt:
            print("error: interrupted; stopping the graph", file=sys.stderr)
            return 130
        finally:
            group.stop()
            log.close()
    result["wall_time_s"] = time.monotonic() - t0
    _finish(result, args.json, not args.no_report)
    return 0


def _process_watch(group: ProcessGroup):
    from ..session import SessionError

    def check() -> None:
        dead = group.first_dead()
        if dead is not None:
            tail = "; ".join(dead.lines[-3:])
            raise SessionError(
                f"node {dead.name} died (exit status {dead.returncode})"
                + (f"; its last output: {tail}" if tail else "")
            )

    return check


def run_measure(args: argparse.Namespace) -> int:
    from ..graph import REQUIRED_NODES
    from ..session import SessionError

    interrupt_on_termination()
    try:
        domain = _env_domain()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    opts = _options(args)
    seen: dict[str, float] = {}
    holder: dict = {}

    def check() -> None:
        node = holder.get("node")
        if node is None:
            return
        names = set(node.get_node_names())
        now = time.monotonic()
        for name in REQUIRED_NODES:
            if name in names:
                seen[name] = now
            elif name in seen and now - seen[name] > 2.0:
                raise SessionError(f"node {name} left the graph (crashed or stopped)")

    print(f"nbvs measure: session {opts.session_id} on DDS domain {domain}", flush=True)
    t0 = time.monotonic()
    try:
        result = _client_session(domain, check, opts, holder)
    except SessionError as exc:
        print(f"error: session failed: {exc}", file=sys.stderr, flush=True)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted; the session's goals were cancelled", file=sys.stderr)
        return 130
    result["wall_time_s"] = time.monotonic() - t0
    _finish(result, args.json, not args.no_report)
    return 0
