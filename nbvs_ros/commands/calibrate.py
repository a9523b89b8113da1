"""``nbvs calibrate``: approach -> sensitivity (force curve) -> withdraw -> thermal tune.

A calibration-only session that prints K_t and C_t with their uncertainties: on a launched
simulated graph (as ``nbvs demo``, :func:`~nbvs_ros.commands.demo.launched_session`) or,
with ``--running``, on the graph already running on ``$ROS_DOMAIN_ID`` (as ``nbvs measure``,
:func:`~nbvs_ros.commands.measure.running_session`), where ``--apply`` sets the result on the
running deflection_sensor.  The calibration is recorded; no report is built.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from . import argtypes, flags, rigs
from .demo import LaunchedGraph, launched_session
from .measure import running_session

if TYPE_CHECKING:
    from ..session.options import SessionOptions


def register(sub: Any) -> None:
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
    flags.add_rig_file_flag(p)
    p.set_defaults(func=run_calibrate)


def calibration_options(args: argparse.Namespace) -> SessionOptions:
    """The options of a calibration-only session: the trajectory_server's own settings
    (checked against the graph as any session's), one learning iteration at most."""
    # Heavy lazy imports (nbvs_msgs, rclpy through the session package).
    from ..msgconv import trajectory_spec
    from ..session.options import SessionOptions

    request = flags.trajectory_request(None)
    return SessionOptions(
        session_id=args.session_id or flags.new_session_id(),
        spec=trajectory_spec(**request),
        trajectory_request=request,
        max_iterations=1,
        calibrate_only=True,
        apply_calibration=args.apply,
    )


def run_calibrate(args: argparse.Namespace) -> int:
    """``nbvs calibrate``: a calibration-only session (launched graph, or --running)."""
    if args.apply and not args.running:
        print(
            "error: --apply sets the result on a running graph's sensor: use it with "
            "--running (a launched demo graph is stopped at the end)",
            file=sys.stderr,
        )
        return 2
    if args.running:
        return running_session(calibration_options(args), args.json, report=False)
    try:  # the launched graph's trajectory_server params are checked as the demo's
        overrides = flags.trajectory_overrides(
            flags.trajectory_request(None), args.config_dir, False
        )
    except ValueError as exc:
        print(f"error: {flags.flag_names(str(exc))}", file=sys.stderr)
        return 2
    setup = LaunchedGraph.of(args, report=False)
    return launched_session(calibration_options(args), setup, overrides)
