"""The ``nbvs`` command line: one entry point, one subcommand per job.

Subcommands register themselves through a ``register(subparsers)`` function in
``nbvs_ros.commands.<name>`` and run through the ``func`` default they set; heavy imports
(rclpy, scipy) happen inside the subcommand, so ``nbvs --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Any

import nbvs_ros

#: Subcommand modules under nbvs_ros.commands, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "launch", "demo", "measure", "calibrate", "analyze", "batch", "bag", "report", "simdaq", "map",
)  # fmt: skip


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage dump): flag, value, fix.

    Subparsers inherit the class, so every ``nbvs`` subcommand reports the same way, with
    exit status 2 before anything is started.
    """

    def error(self, message: str):  # NoReturn in typeshed
        self.exit(2, f"{self.prog}: error: {message}; see `{self.prog} --help`\n")


class _Version(argparse.Action):
    """``--version``: the version is looked up only when asked for (nbvs_ros.__version__)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.update(nargs=0, default=argparse.SUPPRESS)  # as argparse's own: no args.version
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, *_args: Any, **_kwargs: Any) -> None:
        print(f"nbvs_ros {nbvs_ros.__version__}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="nbvs",
        description=(
            "Nanoscale broadband viscoelastic spectroscopy on ROS 2: learn a band-limited "
            "white-noise force by MIIC, replay it on a hard reference, identify the "
            "complex compliance and its Prony series."
        ),
    )
    parser.add_argument("--version", action=_Version, help="show program's version number and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"nbvs_ros.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
