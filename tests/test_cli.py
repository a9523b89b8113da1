"""The nbvs entry point installed by bootstrap."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import nbvs_ros

NBVS = Path(sys.prefix) / "bin" / "nbvs"


def test_version_and_help() -> None:
    out = subprocess.run([str(NBVS), "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == f"nbvs_ros {nbvs_ros.__version__}"
    out = subprocess.run([str(NBVS), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "usage: nbvs" in out.stdout


def test_unknown_subcommand_fails() -> None:
    out = subprocess.run([str(NBVS), "frobnicate"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "invalid choice" in out.stderr


def test_measure_no_record_flag_turns_recording_off() -> None:
    from nbvs_ros.cli import build_parser
    from nbvs_ros.commands.flags import session_options as _options

    parser = build_parser()
    assert _options(parser.parse_args(["measure"])).record is True
    assert _options(parser.parse_args(["measure", "--no-record"])).record is False
    assert _options(parser.parse_args(["demo"])).record is True  # a demo always records
