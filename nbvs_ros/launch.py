"""The node graph as separate processes (``ros2 launch`` is not on PyPI, so this is ours).

``start_graph`` starts every node executable with ``--ros-args --params-file
<config_dir>/<node>.yaml`` (every file must exist: a missing one is refused before any node
starts) on one DDS domain, prefixes their output with the node name and
returns the :class:`~nbvs_ros.procs.ProcessGroup` that stops and reaps them all.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

from .graph import GRAPH_NODES, RIG_NODES
from .procs import ProcessGroup, ros_env


def default_config_dir() -> Path:
    """``config/`` of the source tree, else ``share/nbvs_ros/config`` of the install."""
    src = Path(__file__).resolve().parent.parent / "config"
    if src.is_dir():
        return src
    return Path(sys.prefix) / "share" / "nbvs_ros" / "config"


def node_executable(name: str) -> str:
    """The node's console script next to this interpreter (``.venv/bin/<name>``)."""
    exe = Path(sys.executable).parent / name
    if exe.exists():
        return str(exe)
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(
            f"node executable {name!r} not found next to {sys.executable} "
            "or on PATH; run scripts/bootstrap.py"
        )
    return found


def params_file(name: str, config_dir: Path) -> Path:
    """``<config_dir>/<name>.yaml``; FileNotFoundError naming it and the fix when missing.

    A missing file is never skipped: the node would run on its defaults (e.g. the driver's
    150 V limit) while the user believes their file is in force.
    """
    path = Path(config_dir) / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(
            f"params file {path} is missing (the {name} node would run on its defaults); "
            f"copy {default_config_dir() / path.name} into {path.parent} and edit it"
        )
    return path


def node_argv(name: str, config_dir: Path) -> list[str]:
    """The command line of node ``name`` with ``--params-file <config_dir>/<name>.yaml``."""
    return [
        node_executable(name),
        "--ros-args",
        "--params-file",
        str(params_file(name, config_dir)),
    ]


def start_graph(
    domain_id: int,
    *,
    sim: bool = True,
    config_dir: Path | None = None,
    sink: Callable[[str], None] | None = None,
    extra: tuple[str, ...] = (),
    cwd: Path | None = None,
) -> ProcessGroup:
    """Start the graph (with ``sim_plant`` when ``sim``) plus ``extra`` nodes.

    ``cwd``: working directory of the nodes (the recorder's relative ``bags/`` lives there).
    """
    cdir = Path(config_dir) if config_dir is not None else default_config_dir()
    if not cdir.is_dir():
        raise FileNotFoundError(f"config directory {cdir} does not exist; pass --config-dir")
    names = (RIG_NODES if sim else ()) + GRAPH_NODES + tuple(extra)
    argvs = {name: node_argv(name, cdir) for name in names}  # refuse before starting anything
    group = ProcessGroup(env=ros_env(domain_id), sink=sink)
    try:
        for name in names:
            group.start(name, argvs[name], cwd=cwd)
    except BaseException:
        group.stop()
        raise
    return group


def supervise(group: ProcessGroup, poll_s: float = 0.2) -> str:
    """Block until a child exits (returns its description) or Ctrl-C (returns 'interrupted')."""
    try:
        while True:
            dead = group.first_dead()
            if dead is not None:
                return f"node {dead.name} exited with status {dead.returncode}"
            time.sleep(poll_s)
    except KeyboardInterrupt:
        return "interrupted"
