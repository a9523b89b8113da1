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
