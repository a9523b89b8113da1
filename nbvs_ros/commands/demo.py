"""``nbvs launch``, ``nbvs demo`` and ``nbvs measure``: the node graph and whole sessions.

* ``launch [--sim]``: start the graph as separate processes and supervise it until Ctrl-C or
  until a node dies (then all are stopped; exit status 1).
* ``demo``: launch the simulated graph on a private DDS domain, run one session, print
  Table I/II, stop the graph.  ``--json OUT`` writes the summary.
* ``measure``: the same session against a graph that is already running (a real rig's nodes
  started by hand with ``ros2 run``), on ``ROS_DOMAIN_ID`` of the environment.

``--json`` is written for every session: ``"ok": true`` and the summary, or ``"ok": false``
with ``"error"`` and whatever is known (session id, bag, wall time) after a failure or
Ctrl-C (exit status 1 / 130).  It is written before the report is built.  Everything these
commands start, and their own rclpy context, discovers on this host only unless
``ROS_AUTOMATIC_DISCOVERY_RANGE`` is set (e.g. ``SUBNET`` for a rig on several machines).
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

from ..core.control.trajectory import MIN_PRELOAD_TO_RMS
from ..launch import default_config_dir, start_graph, supervise
from ..procs import ProcessGroup, allocate_domain_id, default_discovery, interrupt_on_termination
from . import argtypes, rigs


def register(sub) -> None:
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
    _add_rig_flag(p)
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
            help="stop learning once the AC-part E2 (relative to z_d - mean, as in the "
            "paper's Table I; not the whole-signal E2) is at or below this (0..100 %%); "
            "0 = until it stalls",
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
        p.add_argument(
            "--calibrate",
            action="store_true",
            help="approach and calibrate first (InvOLS from a force curve on the hard "
            "reference, K_t from a thermal tune), apply it to the deflection sensor, approach "
            "the sample to the preload; withdraw at the end and on any failure",
        )
        _add_trajectory_flags(p)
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
            _add_rig_flag(p)
            p.add_argument(
                "--rig",
                choices=rigs.DEMO_RIGS,
                default="sim",
                help="sim = the simulated plant node; nidaqmx-sim = daq_rig and xy_stage "
                "through the real nidaqmx library against a private `nbvs sim-daq` "
                "(default: sim)",
            )
        p.set_defaults(func=run_demo if name == "demo" else run_measure)

    p = sub.add_parser(
        "calibrate",
        help="approach -> sensitivity (force curve) -> withdraw -> thermal tune; prints K_t "
        "and C_t with their uncertainties",
    )
    p.add_argument("--json", type=Path, default=None, help="write the calibration summary")
    p.add_argument("--session-id", type=argtypes.session_id, default=None)
    p.add_argument(
        "--running",
        action="store_true",
        help="calibrate the graph already running on $ROS_DOMAIN_ID (like nbvs measure); "
        "default: launch a simulated graph (like nbvs demo)",
    )
    p.add_argument(
        "--apply",
        action="store_true",
        help="with --running: set the result on the running deflection_sensor",
    )
    p.add_argument("--config-dir", type=Path, default=None, help="params YAML directory")
    p.add_argument("--log", type=Path, default=None, help="node log file")
    p.add_argument("--rig", choices=rigs.DEMO_RIGS, default="sim", help="as for nbvs demo")
    _add_rig_flag(p)
    p.set_defaults(func=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    """``nbvs calibrate``: a calibration-only session (launched graph, or --running)."""
    for key, value in (
        ("iterations", 1),
        ("target_e2", 0.0),
        ("order", 4),
        ("method", "joint"),
        ("seed", 0),
        ("no_report", True),
        ("calibrate", False),
        ("no_record", False),
        ("force_preload", False),
        *((k, None) for k in ("kind", "rms", "preload", "duration", "cutoff")),
        *((k, None) for k in ("sample_rate", "f_min")),
    ):
        setattr(args, key, value)
    args.calibrate_only = True
    if args.apply and not args.running:
        print(
            "error: --apply sets the result on a running graph's sensor: use it with "
            "--running (a launched demo graph is stopped at the end)",
            file=sys.stderr,
        )
        return 2
    return run_measure(args) if args.running else run_demo(args)


def _env_domain() -> int:
    text = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    if not text.isdigit() or int(text) > 232:
        raise ValueError(
            f"ROS_DOMAIN_ID={text!r} is not a DDS domain id (0..232); fix the environment variable"
        )
    return int(text)


def _session_id() -> str:
    """A default session id: UTC time to the millisecond plus the process id, so two
    sessions started in the same second get different ids (and bags)."""
    now = dt.datetime.now(dt.UTC)
    return f"{now:s%Y%m%dT%H%M%S}{now.microsecond // 1000:03d}-{os.getpid()}"


def run_launch(args: argparse.Namespace) -> int:
    interrupt_on_termination()
    try:
        which = rigs.launch_rig(args)
        domain = args.domain_id if args.domain_id is not None else _env_domain()
        cdir = args.config_dir or default_config_dir()
        rig = _load_rig(args)
        kwargs = _rig_graph_kwargs(rig, None)
        nodes = None
        if which == "nidaqmx":
            nodes = rigs.DAQ_RIG_NODES
            extra = rigs.daq_overrides(args.grpc_address, rigs.config_stage_backend(cdir))
            if extra:
                kwargs = {"overrides": extra}
        print(
            f"nbvs launch: domain {domain}, params from {cdir}"
            + {
                "sim": " (simulated plant)",
                "nidaqmx": " (NI-DAQmx rig via "
                + (
                    f"the gRPC device server {args.grpc_address}"
                    if args.grpc_address
                    else "daq_rig's grpc_address (empty: the local driver)"
                )
                + ")",
                None: "",
            }[which]
        )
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
    announcer = _DeathAnnouncer(domain)
    try:
        why = supervise(group, on_death=announcer.announce)
        print(f"nbvs launch: {why}; stopping all nodes", flush=True)
    finally:
        announcer.close()
        try:
            codes = group.stop()
        except KeyboardInterrupt:  # the first Ctrl-C came during the stop: finish it
            codes = group.stop()
    print("nbvs launch: stopped " + ", ".join(f"{k} ({v})" for k, v in codes.items()))
    return 0 if why == "interrupted" else 1


class _DeathAnnouncer:
    """The launcher's voice on the graph: latches ``node_died`` on /nbvs/graph/events.

    A client (``nbvs measure``) then names the node that died at once instead of telling it
    from the survivors the launcher stops by how long each stays listed.  Best effort: when
    rclpy cannot start here, the launcher still supervises (clients fall back to the graph).
    """

    #: How long the announcement may hold up stopping the survivors (s).
    ACK_S = 1.0

    def __init__(self, domain_id: int) -> None:
        self.ctx = self.node = self.pub = None
        try:
            import rclpy
            from rclpy.context import Context
            from rclpy.node import Node
            from rclpy.signals import SignalHandlerOptions
            from std_msgs.msg import String  # noqa: F401 - fail here, not in announce

            from ..graph import LATCHED_QOS, Topics

            ctx = Context()
            rclpy.init(
                context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO
            )
            self.ctx = ctx
            self.node = Node("nbvs_launch", context=ctx)
            self.pub = self.node.create_publisher(
                String, Topics.GRAPH_EVENTS, LATCHED_QOS.profile()
            )
        except Exception as exc:  # noqa: BLE001 - supervision must not depend on it
            print(f"nbvs launch: warning: cannot announce node deaths ({exc})", flush=True)
            self.close()

    def announce(self, name: str, exit_status: int) -> None:
        if self.pub is None:
            return
        from rclpy.duration import Duration
        from std_msgs.msg import String

        event = {"event": "node_died", "node": name, "exit_status": exit_status}
        try:
            self.pub.publish(String(data=json.dumps(event)))
            self.pub.wait_for_all_acked(Duration(seconds=self.ACK_S))
        except Exception:  # noqa: BLE001 - best effort, see the class docstring
            pass

    def close(self) -> None:
        import rclpy

        if self.node is not None:
            self.node.destroy_node()
            self.node = None
        if self.ctx is not None:
            rclpy.try_shutdown(context=self.ctx)
            self.ctx = None
        self.pub = None


# ------------------------------------------------------------------ trajectory settings


def _add_trajectory_flags(p: argparse.ArgumentParser) -> None:
    """``--kind --rms --preload --duration --cutoff --sample-rate --f-min --force-preload``.

    Unset flags leave the setting to the trajectory_server's parameter (its params file;
    defaults: the paper's white noise, 0.5 nN rms on 3 nN, 6 s at 50 kHz, 4.5 kHz band).
    """
    g = p.add_argument_group(
        "trajectory (unset: the trajectory_server's parameters, config/trajectory_server.yaml)"
    )
    g.add_argument(
        "--kind",
        type=argtypes.trajectory_kind,
        default=None,
        metavar="{" + ",".join(argtypes.TRAJECTORY_KIND_NAMES) + "}",
        help="desired force trajectory kind",
    )
    g.add_argument(
        "--rms",
        type=argtypes.force_N,
        default=None,
        metavar="N",
        help="rms of the fluctuating force (N)",
    )
    g.add_argument(
        "--preload",
        type=argtypes.force_N,
        default=None,
        metavar="N",
        help=f"static preload, the mean force (N); must be >= {MIN_PRELOAD_TO_RMS:g} x rms",
    )
    g.add_argument(
        "--duration", type=argtypes.duration_s, default=None, metavar="S", help="record length (s)"
    )
    g.add_argument(
        "--cutoff",
        type=argtypes.frequency_Hz,
        default=None,
        metavar="HZ",
        help="band limit (Hz), below sample rate / 2",
    )
    g.add_argument(
        "--sample-rate",
        type=argtypes.frequency_Hz,
        default=None,
        metavar="HZ",
        help="sample rate (Hz): demo sets it on every node; measure requires the rig's",
    )
    g.add_argument(
        "--f-min",
        type=argtypes.frequency_Hz,
        default=None,
        metavar="HZ",
        help="lower frequency of multisine / chirp (Hz), below the cutoff",
    )
    g.add_argument(
        "--force-preload",
        action="store_true",
        help=f"allow preload < {MIN_PRELOAD_TO_RMS:g} x rms (the force must still stay > 0)",
    )


#: Core setting names as the flags spell them (the core's messages name the setting).
_FLAGS = (
    ("allow_low_preload", "--force-preload"),
    ("sample_rate_Hz", "--sample-rate"),
    ("duration_s", "--duration"),
    ("preload_N", "--preload"),
    ("cutoff_Hz", "--cutoff"),
    ("f_min_Hz", "--f-min"),
    ("rms_N", "--rms"),
)


def _flag_names(text: str) -> str:
    """A settings message with the flags' names (``--rms`` for ``rms_N``)."""
    for name, flag in _FLAGS:
        text = text.replace(name, flag)
    return text.replace("--force-preload / --force-preload", "--force-preload")


def _trajectory_request(args: argparse.Namespace) -> dict:
    """The settings the flags ask for, core (SI) names; None = the server's parameter."""
    return {
        "kind": args.kind,
        "rms_N": args.rms,
        "preload_N": args.preload,
        "duration_s": args.duration,
        "cutoff_Hz": args.cutoff,
        "sample_rate_Hz": args.sample_rate,
        "f_min_Hz": args.f_min,
        "seed": args.seed,
    }


def _config_trajectory_defaults(config_dir: Path | None):
    """(TrajectorySettings, max_samples) of ``<config_dir>/trajectory_server.yaml``: the
    defaults the demo's trajectory_server will run with.  ValueError for a bad file."""
    import yaml

    from ..core.control.trajectory import TrajectorySettings
    from ..graph import ros_name

    path = (config_dir or default_config_dir()) / "trajectory_server.yaml"
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        values = doc["trajectory_server"]["ros__parameters"]
        if not isinstance(values, dict):
            raise TypeError
    except FileNotFoundError:
        raise ValueError(
            f"params file {path} is missing; copy {default_config_dir() / path.name} there"
        ) from None
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        raise ValueError(
            f"{path} has no trajectory_server: ros__parameters: mapping; fix or regenerate it "
            "(scripts/gen_config.py)"
        ) from None
    base = TrajectorySettings()
    kw = {f: values[ros_name(f)] for f in base.__dict__ if ros_name(f) in values}
    return TrajectorySettings(**{**base.__dict__, **kw}), int(values.get("max_samples", 10**7))


def _demo_trajectory(args: argparse.Namespace):
    """Check the demo's trajectory flags against its config; (settings, node overrides).

    The same rule as the trajectory_server
    (:func:`~nbvs_ros.core.control.trajectory.check_settings`)
    runs here, before anything is launched.  ``--sample-rate`` is set on every node that has
    a rate (the rig refuses blocks at another rate); ``--cutoff`` also ends the estimator's
    fitted band (above it nothing is excited); ``--force-preload`` sets the server's
    ``allow_low_preload``.  ValueError (one line) for bad settings.
    """
    from ..core.control.trajectory import check_settings, resolve_settings

    defaults, max_samples = _config_trajectory_defaults(args.config_dir)
    request = dict(_trajectory_request(args), allow_low_preload=args.force_preload)
    settings = resolve_settings(defaults, **request)
    check_settings(settings, max_samples)
    overrides: dict[str, dict] = {}
    if args.sample_rate is not None:
        for node in ("sim_plant", "z_piezo_driver", "trajectory_server"):
            overrides.setdefault(node, {})["sample_rate_hz"] = float(args.sample_rate)
    if args.cutoff is not None:
        overrides.setdefault("compliance_estimator", {})["cutoff_hz"] = float(args.cutoff)
    if args.force_preload:
        overrides.setdefault("trajectory_server", {})["allow_low_preload"] = True
    return settings, overrides


def _options(args: argparse.Namespace):
    from ..msgconv import trajectory_spec
    from ..session import SessionOptions

    request = _trajectory_request(args)
    return SessionOptions(
        session_id=args.session_id or _session_id(),
        spec=trajectory_spec(**request),
        trajectory_request=request,
        force_preload=args.force_preload,
        max_iterations=args.iterations,
        target_e2_percent=args.target_e2,
        order=args.order,
        method=args.method,
        record=not getattr(args, "no_record", False),
        calibrate=getattr(args, "calibrate", False),
        calibrate_only=getattr(args, "calibrate_only", False),
        apply_calibration=getattr(args, "apply", False),
    )


def _print_report(r) -> None:
    print(
        f"  iteration {r.iteration}: AC part E2 {r.e2_ac_percent:7.3f} %   Einf "
        f"{r.einf_ac_percent:7.3f} %   (whole signal {r.e2_percent:.2f} / "
        f"{r.einf_percent:.2f} %), guarded "
        f"{r.guarded_noise_bins + r.guarded_clipped_bins} bins",
        flush=True,
    )


def _client_session(domain_id: int, check_alive, opts, holder: dict | None = None) -> dict:
    """Run the session from an in-process rclpy node on ``domain_id``; return the summary.

    ``holder['node']`` is set to the client node (for liveness checks that query the graph),
    ``holder['client']`` to the SessionClient (its ``bag`` is known on failure too).  The
    context installs no rclpy signal handlers: those shut the context down on Ctrl-C before
    the session could cancel its goal and close its bag (``interrupt_on_termination`` turns
    the signal into KeyboardInterrupt instead).  The spin thread is joined before the
    context goes: a spin thread alive at interpreter exit aborts the process.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from ..session import SessionClient

    holder = {} if holder is None else holder
    default_discovery()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("nbvs_session", context=ctx)
        holder["node"] = node
        ex = MultiThreadedExecutor(num_threads=4, context=ctx)
        ex.add_node(node)
        stopping = threading.Event()
        spin = threading.Thread(
            target=_spin, args=(ex, stopping), daemon=True, name="nbvs-session-spin"
        )
        spin.start()
        try:
            client = SessionClient(node, check_alive, say=lambda s: print(s, flush=True))
            holder["client"] = client
            return client.run(opts, _print_report)
        finally:
            holder.pop("node", None)
            stopping.set()
            ex.shutdown(timeout_sec=2.0)
            spin.join(timeout=5.0)
            if spin.is_alive():  # still in the wait set: shutting the context wakes it
                rclpy.try_shutdown(context=ctx)
                spin.join(timeout=5.0)
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def _spin(executor, stopping: threading.Event) -> None:
    from rclpy.executors import ExternalShutdownException

    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass
    except BaseException:
        if not stopping.is_set():
            raise
        # rclpy 7.1 can raise InvalidHandle from a callback finishing during teardown.


def _failed(opts, holder: dict, error: str, t0: float) -> dict:
    """The session result of a failed or interrupted session: whatever is known."""
    from ..session.results import error_fields

    client = holder.get("client")
    out = {
        "ok": False,
        "session_id": opts.session_id,
        "error": error,
        **error_fields(error),
        "bag": getattr(client, "bag", "") or "",
        "wall_time_s": time.monotonic() - t0,
    }
    if opts.calibrate or opts.calibrate_only:
        out["withdrawn"] = bool(getattr(client, "withdrawn", False))
    return out


def _write_json(result: dict, json_path: Path | None) -> None:
    if json_path is None:
        return
    json_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = json_path.with_name(json_path.name + ".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(json_path)


def _finish(result: dict, json_path: Path | None, report: bool = True) -> int:
    """Write the JSON, print the tables, build the report; the exit status.

    The JSON comes first, so Ctrl-C afterwards loses nothing: it is one line and exit
    status 130.  A JSON path that cannot be written is one line and exit status 1.
    """
    from ..session import format_tables
    from ..session.results import calibration_table

    code = 0
    try:
        if not _try_write_json(result, json_path):
            code = 1
        print(format_tables(result) if "prony" in result else "")
        print(calibration_table(result))
        print(
            f"\nsession {result['session_id']} done in {result['wall_time_s']:.1f} s"
            + (f"; bag {result['bag']}" if result.get("bag") else ""),
            flush=True,
        )
        if json_path is not None and code == 0:
            print(f"summary written to {json_path}", flush=True)
        if not (report and result.get("bag")):
            return code
        from .report import session_report

        t0 = time.monotonic()
        try:
            page = session_report(Path(result["bag"]))
        except Exception as exc:  # noqa: BLE001 - the measurement is done; say why no report
            print(f"warning: no report ({exc}); run `nbvs report {result['bag']}`", file=sys.stderr)
            return code
        result["report"] = str(page)
        print(f"report: {page} ({time.monotonic() - t0:.1f} s)")
        if code == 0:
            _try_write_json(result, json_path)  # now with the report's path
        return code
    except KeyboardInterrupt:
        hint = f"; run `nbvs report {result['bag']}`" if report and result.get("bag") else ""
        print(f"error: interrupted after the session{hint}", file=sys.stderr)
        return 130


def _try_write_json(result: dict, json_path: Path | None) -> bool:
    try:
        _write_json(result, json_path)
    except OSError as exc:
        print(f"error: cannot write the session summary {json_path}: {exc}", file=sys.stderr)
        return False
    return True


def _fail(result: dict, json_path: Path | None, what: str) -> None:
    print(f"error: {what}", file=sys.stderr, flush=True)
    if result.get("bag"):
        print(f"bag (incomplete): {result['bag']}", file=sys.stderr)
    _try_write_json(result, json_path)


def _stop(group: ProcessGroup) -> None:
    """Stop the graph even if a first Ctrl-C lands in the middle (later ones are ignored)."""
    try:
        group.stop()
    except KeyboardInterrupt:
        group.stop()


def _stop_board(board: ProcessGroup | None) -> None:
    """Stop the demo's private sim-daq (after the graph: daq_rig ramps to 0 V through it)."""
    if board is not None:
        _stop(board)


def run_demo(args: argparse.Namespace) -> int:
    from ..session import SessionError, SettingsRefused

    t0 = time.monotonic()
    try:
        _settings, overrides = _demo_trajectory(args)
    except ValueError as exc:
        print(f"error: {_flag_names(str(exc))}", file=sys.stderr)
        return 2
    opts = _options(args)
    try:
        rig = _load_rig(args)
    except ValueError as exc:
        _fail(_failed(opts, {}, str(exc), t0), args.json, str(exc))
        return 2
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
    default_discovery()
    try:
        lease = allocate_domain_id()
    except RuntimeError as exc:
        _fail(_failed(opts, {}, str(exc), t0), args.json, str(exc))
        return 2
    holder: dict = {}
    board: ProcessGroup | None = None  # the private nbvs sim-daq of --rig nidaqmx-sim
    with lease:
        print(
            f"nbvs demo: session {opts.session_id}, "
            + (
                "simulated graph"
                if args.rig == "sim"
                else "daq_rig via nidaqmx + gRPC on a private nbvs sim-daq"
            )
            + f" on DDS domain {lease.domain_id}, node logs in {log_path}",
            flush=True,
        )
        try:
            merged = rigs.for_rig_nodes(
                rigs.merge(rig.overrides if rig is not None else {}, overrides), args.rig
            )
            nodes = None
            if args.rig == "nidaqmx-sim":
                board, address = rigs.start_sim_daq(args.rig_file, sink=sink)
                print(f"nbvs demo: sim-daq listening on {address}", flush=True)
                merged = rigs.merge(merged, rigs.daq_overrides(address, "sim"))
                nodes = rigs.DAQ_RIG_NODES
            group = start_graph(
                lease.domain_id,
                sim=True,
                config_dir=args.config_dir,
                sink=sink,
                rig=nodes,
                **_graph_overrides(None, merged, _overrides_record_dir(args, opts.session_id)),
            )
        except (FileNotFoundError, OSError, ValueError, RuntimeError) as exc:
            _stop_board(board)
            log.close()
            _fail(_failed(opts, holder, str(exc), t0), args.json, str(exc))
            return 2
        except KeyboardInterrupt:
            _stop_board(board)
            log.close()
            _fail(_failed(opts, holder, "interrupted", t0), args.json, "interrupted")
            return 130
        # A failure is reported (and its JSON written) before the graph is stopped.
        try:
            result = _client_session(lease.domain_id, _process_watch(group), opts, holder)
        except SettingsRefused as exc:
            what = _flag_names(str(exc))
            _fail(_failed(opts, holder, what, t0), args.json, what)
            return 2
        except SessionError as exc:
            _fail(_failed(opts, holder, str(exc), t0), args.json, f"session failed: {exc}")
            return 1
        except KeyboardInterrupt:
            what = "interrupted; stopping the graph"
            _fail(_failed(opts, holder, "interrupted", t0), args.json, what)
            return 130
        finally:
            try:
                _stop(group)
            finally:
                _stop_board(board)
                log.close()
    result["wall_time_s"] = time.monotonic() - t0
    if rig is not None:
        result["rig_description"] = {"file": rig.path, **rig.description}
    return _finish(result, args.json, not args.no_report)


def _add_rig_flag(p) -> None:
    p.add_argument(
        "--rig-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="rig description YAML for the simulated plant (see config/rigs/example_rig.yaml)",
    )


def _load_rig(args: argparse.Namespace):
    """The loaded ``--rig-file`` description, or None; RigFileError (a ValueError) if bad."""
    if getattr(args, "rig_file", None) is None:
        return None
    from ..io.rig_file import load_rig_file

    return load_rig_file(args.rig_file)


def _overrides_record_dir(args: argparse.Namespace, session_id: str) -> Path:
    """Where a demo keeps its override params files (rig file, trajectory flags): next to
    the session output, as the record of what ran."""
    base = args.json.parent if args.json else Path(".")
    return base / f"{session_id}-params"


def _rig_graph_kwargs(rig, overrides_dir: Path | None) -> dict:
    """``start_graph`` keywords of a rig description (none without one)."""
    return _graph_overrides(rig, {}, overrides_dir)


def _graph_overrides(rig, flags: dict, overrides_dir: Path | None) -> dict:
    """``start_graph`` keywords: the rig description's parameters, then the command line's
    (trajectory flags such as ``--sample-rate``), which win for the same parameter."""
    merged: dict[str, dict] = {}
    for source in (rig.overrides if rig is not None else {}, flags or {}):
        for node, values in source.items():
            merged.setdefault(node, {}).update(values)
    if not merged:
        return {}
    return {"overrides": merged, "overrides_dir": overrides_dir}


def _process_watch(group: ProcessGroup):
    from ..session import NodeDied

    def check() -> None:
        dead = group.first_dead()
        if dead is not None:
            tail = "; ".join(dead.lines[-3:])
            raise NodeDied(
                f"node {dead.name} died (exit status {dead.returncode})"
                + (f"; its last output: {tail}" if tail else ""),
                (dead.name,),
            )

    return check


def run_measure(args: argparse.Namespace) -> int:
    from ..session import SessionError, SettingsRefused

    interrupt_on_termination()
    default_discovery()
    try:
        domain = _env_domain()
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    opts = _options(args)
    holder: dict = {}
    check = _graph_watch(holder)
    print(f"nbvs measure: session {opts.session_id} on DDS domain {domain}", flush=True)
    t0 = time.monotonic()
    try:
        result = _client_session(domain, check, opts, holder)
    except SettingsRefused as exc:
        what = _flag_names(str(exc))
        _fail(_failed(opts, holder, what, t0), args.json, what)
        return 2
    except SessionError as exc:
        _fail(_failed(opts, holder, str(exc), t0), args.json, f"session failed: {exc}")
        return 1
    except KeyboardInterrupt:
        what = "interrupted; the session's goals were cancelled"
        _fail(_failed(opts, holder, "interrupted", t0), args.json, what)
        return 130
    result["wall_time_s"] = time.monotonic() - t0
    return _finish(result, args.json, not args.no_report)


#: A required node absent from the graph this long (s) has left it.
GONE_AFTER_S = 2.0
#: Several listed nodes not answering: how long (s) to wait for the ones merely shutting
#: down to leave, so the one left listed is the one that died.  Longer than a DDS lease
#: (~20 s): if even the dead node's entry expires meanwhile, it is the last one to leave.
SETTLE_S = 25.0


def _graph_watch(holder: dict, gone_after_s: float = GONE_AFTER_S):
    """Liveness check for ``measure``: name the required node that stopped.

    ``nbvs launch`` latches a ``node_died`` event on /nbvs/graph/events before it stops the
    rest of the graph: when one arrives, that node is named.  Without it (another launcher):
    A node that exits cleanly leaves the graph at once; a killed one stays listed until its
    DDS lease expires (~20 s).  ``nbvs launch`` stops the whole graph when one node dies, so
    the survivors leave first and the dead node is the one still listed: when required nodes
    have been missing for ``gone_after_s``, the ones still listed are probed (their
    parameter service); of those that do not answer, the ones that leave the graph within
    ``SETTLE_S`` were only shutting down, and the one that stays is named as the node that
    died.
    """
    from ..graph import LATCHED_QOS, REQUIRED_NODES, Topics
    from ..session import NodeDied

    seen: set[str] = set()
    missing_since: dict[str, float] = {}
    deaths: list[dict] = []

    def on_event(msg) -> None:
        try:
            event = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(event, dict) and event.get("event") == "node_died":
            deaths.append(event)

    def check() -> None:
        node = holder.get("node")
        if node is None:
            return
        if holder.get("events_node") is not node:  # the launcher's announcements (if any)
            from std_msgs.msg import String

            node.create_subscription(String, Topics.GRAPH_EVENTS, on_event, LATCHED_QOS.profile())
            holder["events_node"] = node
        if deaths:
            d = deaths[0]
            name = str(d.get("node", "?"))
            raise NodeDied(
                f"node {name} died (exit status {d.get('exit_status')}, reported by nbvs "
                "launch, which stopped the rest of the graph)",
                (name,),
            )
        names = set(node.get_node_names())
        now = time.monotonic()
        gone = []
        for name in REQUIRED_NODES:
            if name in names:
                seen.add(name)
                missing_since.pop(name, None)
            elif name in seen:
                since = missing_since.setdefault(name, now)
                if now - since > gone_after_s:
                    gone.append(name)
        if not gone:
            return
        dead = _unanswering(node, [n for n in REQUIRED_NODES if n in seen and n in names])
        deadline = time.monotonic() + SETTLE_S
        while len(dead) > 1 and time.monotonic() < deadline:
            time.sleep(0.2)
            listed = set(node.get_node_names())
            still = [n for n in dead if n in listed]
            # A clean exit leaves the graph at once, a killed node only when its lease
            # expires: the candidates that leave first were shutting down.
            if not still:
                break  # the last ones left within one poll: they cannot be told apart
            dead = still
        if dead:
            raise NodeDied(
                f"node {', '.join(dead)} died (still listed in the graph but no longer "
                f"answering); the rest of the graph stopped after it",
                tuple(dead),
            )
        raise NodeDied(f"node {', '.join(gone)} left the graph (crashed or stopped)", tuple(gone))

    return check


def _unanswering(node, names: list[str], attempts: int = 3, timeout_s: float = 0.7) -> list[str]:
    """Those of ``names`` that do not answer their list_parameters service (probed at once)."""
    from rcl_interfaces.srv import ListParameters

    from ..waiting import WaitTimeout, wait_until

    clients = {n: node.create_client(ListParameters, f"/{n}/list_parameters") for n in names}
    pending = list(names)
    try:
        for _ in range(attempts):  # a just-created client can lose its first response
            if not pending:
                break
            futures = {n: clients[n].call_async(ListParameters.Request()) for n in pending}
            try:
                wait_until(
                    lambda fs=futures: all(f.done() for f in fs.values()),
                    timeout_s,
                    "",
                    poll_s=0.05,
                )
            except WaitTimeout:
                pass
            pending = [n for n in pending if not futures[n].done()]
        return pending
    finally:
        for c in clients.values():
            node.destroy_client(c)
