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


def test_the_version_is_package_xmls_and_looked_up_only_when_asked_for() -> None:
    """``import nbvs_ros`` and building the CLI's parser do not look nbvs_ros's version up
    (a scan of the installed distributions, ~40 ms at every node or command start);
    ``__version__`` then reads package.xml's."""
    code = (
        "import importlib.metadata as m; asked = []; real = m.version\n"
        "m.version = lambda name: asked.append(name) or real(name)\n"
        "import nbvs_ros.cli; nbvs_ros.cli.build_parser(); print(asked)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "nbvs_ros" not in out.stdout, out.stdout  # (mcap asks for its own at import)
    xml = (Path(__file__).resolve().parents[1] / "package.xml").read_text()
    assert f"<version>{nbvs_ros.__version__}</version>" in xml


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
