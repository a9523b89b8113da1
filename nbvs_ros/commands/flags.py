"""The flags several commands share, and what they mean: session options, trajectory checks.

* :func:`add_session_flags` (``demo``, ``measure``): ``--json --session-id --no-report
  --calibrate``, the learning flags and the trajectory flags.
* :func:`add_learning_flags` (also ``map``): ``--iterations --target-e2 --order --method
  --seed``.
* :func:`add_trajectory_flags` (also ``map``): ``--kind --rms --preload --duration --cutoff
  --sample-rate --f-min --force-preload``; unset flags leave the setting to the
  trajectory_server's parameter.
* :func:`add_rig_file_flag`: ``--rig-file``.

:func:`session_options` builds the :class:`~nbvs_ros.session.SessionOptions` of a session
command from its parsed flags; :func:`trajectory_overrides` checks the trajectory flags of a
launched graph against its params files before anything starts.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..core.control.trajectory import (
    MIN_PRELOAD_TO_RMS,
    TrajectorySettings,
    check_settings,
    resolve_settings,
)
from ..graph import ros_name
from ..launch import default_config_dir
from . import argtypes

if TYPE_CHECKING:
    from ..session.options import SessionOptions

#: Core setting names as the flags spell them (the core's messages name the setting).
FLAG_OF_SETTING = (
    ("allow_low_preload", "--force-preload"),
    ("sample_rate_Hz", "--sample-rate"),
    ("duration_s", "--duration"),
    ("preload_N", "--preload"),
    ("cutoff_Hz", "--cutoff"),
    ("f_min_Hz", "--f-min"),
    ("rms_N", "--rms"),
)


def add_learning_flags(p: argparse.ArgumentParser) -> None:
    """``--iterations --target-e2 --order --method --seed``: how MIIC learns, how Prony fits."""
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
    p.add_argument("--seed", type=argtypes.seed, default=0, help="trajectory seed (0..4294967295)")


def add_session_flags(p: argparse.ArgumentParser) -> None:
    """The flags of one session (``nbvs demo``, ``nbvs measure``)."""
    p.add_argument("--json", type=Path, default=None, help="write the session summary")
    add_learning_flags(p)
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
    add_trajectory_flags(p)


def add_rig_file_flag(p: argparse.ArgumentParser) -> None:
    """``--rig-file FILE``: a rig description for the simulated plant."""
    p.add_argument(
        "--rig-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="rig description YAML for the simulated plant (see config/rigs/example_rig.yaml)",
    )


def add_trajectory_flags(p: argparse.ArgumentParser) -> None:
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
        "--rms", type=argtypes.force_N, default=None, metavar="N",
        help="rms of the fluctuating force (N)",
    )  # fmt: skip
    g.add_argument(
        "--preload", type=argtypes.force_N, default=None, metavar="N",
        help=f"static preload, the mean force (N); must be >= {MIN_PRELOAD_TO_RMS:g} x rms",
    )  # fmt: skip
    g.add_argument(
        "--duration", type=argtypes.duration_s, default=None, metavar="S", help="record length (s)"
    )
    g.add_argument(
        "--cutoff", type=argtypes.frequency_Hz, default=None, metavar="HZ",
        help="band limit (Hz), below sample rate / 2",
    )  # fmt: skip
    g.add_argument(
        "--sample-rate", type=argtypes.frequency_Hz, default=None, metavar="HZ",
        help="sample rate (Hz): demo sets it on every node; measure requires the rig's",
    )  # fmt: skip
    g.add_argument(
        "--f-min", type=argtypes.frequency_Hz, default=None, metavar="HZ",
        help="lower frequency of multisine / chirp (Hz), below the cutoff",
    )  # fmt: skip
    g.add_argument(
        "--force-preload",
        action="store_true",
        help=f"allow preload < {MIN_PRELOAD_TO_RMS:g} x rms (the force must still stay > 0)",
    )


def flag_names(text: str) -> str:
    """A settings message with the flags' names (``--rms`` for ``rms_N``)."""
    for name, flag in FLAG_OF_SETTING:
        text = text.replace(name, flag)
    return text.replace("--force-preload / --force-preload", "--force-preload")


def trajectory_request(args: argparse.Namespace | None, seed: int = 0) -> dict[str, Any]:
    """The settings the trajectory flags ask for, core (SI) names; None = the server's.

    ``args`` None: no flags (``nbvs calibrate``): every setting the server's, ``seed``.
    """
    if args is None:
        names = ("rms_N", "preload_N", "duration_s", "cutoff_Hz", "sample_rate_Hz", "f_min_Hz")
        return {"kind": None, **dict.fromkeys(names), "seed": seed}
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


def config_trajectory_defaults(config_dir: Path | None) -> tuple[TrajectorySettings, int]:
    """(TrajectorySettings, max_samples) of ``<config_dir>/trajectory_server.yaml``: the
    defaults a launched trajectory_server will run with.  ValueError for a bad file."""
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


def trajectory_overrides(
    request: dict[str, Any], config_dir: Path | None, force_preload: bool
) -> dict[str, dict]:
    """Check a launched graph's trajectory request against its config; the node overrides.

    The same rule as the trajectory_server
    (:func:`~nbvs_ros.core.control.trajectory.check_settings`) runs here, before anything is
    launched.  ``sample_rate_Hz`` is set on every node that has a rate (the rig refuses
    blocks at another rate); ``cutoff_Hz`` also ends the estimator's fitted band (above it
    nothing is excited); ``force_preload`` sets the server's ``allow_low_preload``.
    ValueError (one line, core names: see :func:`flag_names`) for bad settings.
    """
    defaults, max_samples = config_trajectory_defaults(config_dir)
    settings = resolve_settings(defaults, **request, allow_low_preload=force_preload)
    check_settings(settings, max_samples)
    overrides: dict[str, dict] = {}
    rate, cutoff = request["sample_rate_Hz"], request["cutoff_Hz"]
    if rate is not None:
        for node in ("sim_plant", "z_piezo_driver", "trajectory_server"):
            overrides.setdefault(node, {})["sample_rate_hz"] = float(rate)
    if cutoff is not None:
        overrides.setdefault("compliance_estimator", {})["cutoff_hz"] = float(cutoff)
    if force_preload:
        overrides.setdefault("trajectory_server", {})["allow_low_preload"] = True
    return overrides


def new_session_id() -> str:
    """A default session id: UTC time to the millisecond plus the process id, so two
    sessions started in the same second get different ids (and bags)."""
    now = dt.datetime.now(dt.UTC)
    return f"{now:s%Y%m%dT%H%M%S}{now.microsecond // 1000:03d}-{os.getpid()}"


def session_options(args: argparse.Namespace, session_id: str | None = None) -> SessionOptions:
    """The SessionOptions of a session command's parsed flags (``demo``, ``measure``, ``map``).

    ``session_id``: the session's id (default: ``--session-id``, else :func:`new_session_id`).
    """
    # Heavy lazy imports (nbvs_msgs, rclpy through the session package): `nbvs --help`
    # does not load them.
    from ..msgconv import trajectory_spec
    from ..session.options import SessionOptions

    request = trajectory_request(args)
    return SessionOptions(
        session_id=session_id or getattr(args, "session_id", None) or new_session_id(),
        spec=trajectory_spec(**request),
        trajectory_request=request,
        force_preload=args.force_preload,
        max_iterations=args.iterations,
        target_e2_percent=args.target_e2,
        order=args.order,
        method=args.method,
        record=not getattr(args, "no_record", False),
        calibrate=getattr(args, "calibrate", False),
    )


def env_domain() -> int:
    """``ROS_DOMAIN_ID`` of the environment (empty or unset: 0); ValueError if not 0..232."""
    text = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
    if not text.isdigit() or int(text) > argtypes.MAX_DOMAIN_ID:
        raise ValueError(
            f"ROS_DOMAIN_ID={text!r} is not a DDS domain id (0..232); fix the environment variable"
        )
    return int(text)
