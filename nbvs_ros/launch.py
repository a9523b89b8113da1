"""The node graph as separate processes (``ros2 launch`` is not on PyPI, so this is ours).

``start_graph`` starts every node executable with ``--ros-args --params-file
<config_dir>/<node>.yaml`` (every file must exist: a missing one is refused before any node
starts) on one DDS domain, prefixes their output with the node name and
returns the :class:`~nbvs_ros.procs.ProcessGroup` that stops and reaps them all.
Per-node ``overrides`` (a session's trajectory sample rate, a rig description) are written
as a second params file ``<overrides_dir>/<node>.override.yaml`` after the first: rcl
applies params files in order, so the override wins, and the file stays as a record of
exactly what ran.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import yaml

from .graph import GRAPH_NODES, HARDWARE_NODES, RIG_NODES
from .procs import DUMP_STACKS_SIGNAL, ProcessGroup, ros_env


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


def node_command(name: str) -> list[str]:
    """How to run node ``name``: its console script, else ``python -m nbvs_ros.nodes.<name>``.

    The fallback runs a node of this source tree whose console script is not installed yet
    (a node added since the last ``pip install -e`` / bootstrap)."""
    try:
        return [node_executable(name)]
    except FileNotFoundError:
        if (Path(__file__).resolve().parent / "nodes" / f"{name}.py").is_file():
            return [sys.executable, "-m", f"nbvs_ros.nodes.{name}"]
        raise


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


def node_argv(name: str, config_dir: Path, override: Path | None = None) -> list[str]:
    """The command line of node ``name`` with ``--params-file <config_dir>/<name>.yaml``
    (and a second ``--params-file override`` when given: later files win)."""
    argv = [
        *node_command(name),
        "--ros-args",
        "--params-file",
        str(params_file(name, config_dir)),
    ]
    if override is not None:
        argv += ["--params-file", str(override)]
    return argv


def write_overrides(overrides: Mapping[str, Mapping[str, Any]], directory: Path) -> dict[str, Path]:
    """Write ``{node: {parameter: value}}`` as ``<directory>/<node>.override.yaml`` files.

    Values must be YAML scalars or lists of them (what ROS parameters hold); returns the
    file of each node.  The directory is created; an existing override file is replaced.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for node, values in overrides.items():
        if not values:
            continue
        path = directory / f"{node}.override.yaml"
        doc = {node: {"ros__parameters": dict(values)}}
        path.write_text(yaml.safe_dump(doc, sort_keys=True), encoding="utf-8")
        paths[node] = path
    return paths


def rig_nodes(sim: bool = True, rig: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The rig side of a graph: ``rig`` if given (checked against the registry), else the
    sim plant when ``sim``; ValueError naming an unknown node and the allowed ones."""
    if rig is None:
        return RIG_NODES if sim else ()
    allowed = RIG_NODES + HARDWARE_NODES
    unknown = [name for name in rig if name not in allowed]
    if unknown:
        raise ValueError(
            f"unknown rig node {', '.join(unknown)}; the rig side is one of {', '.join(allowed)}"
        )
    return tuple(dict.fromkeys(rig))


def start_graph(
    domain_id: int,
    *,
    sim: bool = True,
    config_dir: Path | None = None,
    sink: Callable[[str], None] | None = None,
    extra: tuple[str, ...] = (),
    cwd: Path | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    overrides_dir: Path | None = None,
    rig: tuple[str, ...] | None = None,
) -> ProcessGroup:
    """Start the graph (with the rig nodes when ``sim``) plus ``extra`` nodes.

    ``rig_nodes``: the rig side to start (default with ``sim``: the registry's rig nodes,
    sim_plant and xy_stage; e.g. a real rig's node and xy_stage instead).

    ``rig``: the rig nodes to start instead of the ``sim`` choice, e.g. ``("daq_rig",)`` on
    a real rig (any ``rig`` or ``hardware`` node of the registry; unknown names are refused
    before anything starts); None (default) = the sim plant when ``sim``, else none.

    ``cwd``: working directory of the nodes (the recorder's relative ``bags/`` lives there).
    ``overrides``: ``{node: {parameter: value}}`` applied over the config dir's files, written
    to ``overrides_dir`` (default: a new temporary directory); a node not started is refused.
    """
    cdir = Path(config_dir) if config_dir is not None else default_config_dir()
    if not cdir.is_dir():
        raise FileNotFoundError(f"config directory {cdir} does not exist; pass --config-dir")
    names = rig_nodes(sim, rig) + GRAPH_NODES + tuple(extra)
    unknown = sorted(set(overrides or {}) - set(names))
    if unknown:
        raise ValueError(
            f"parameter overrides for {', '.join(unknown)}, which this graph does not start "
            f"(it starts {', '.join(names)})"
        )
    files: dict[str, Path] = {}
    if overrides:
        odir = Path(overrides_dir or tempfile.mkdtemp(prefix="nbvs-overrides-"))
        files = write_overrides(overrides, odir)
    # refuse before starting anything
    argvs = {name: node_argv(name, cdir, files.get(name)) for name in names}
    group = ProcessGroup(env=ros_env(domain_id), sink=sink)
    try:
        for name in names:
            group.start(name, argvs[name], cwd=cwd)
    except BaseException:
        group.stop()
        raise
    return group


def supervise(
    group: ProcessGroup, poll_s: float = 0.2, on_death: Callable[[str, int], None] | None = None
) -> str:
    """Block until a child exits (returns its description) or Ctrl-C (returns 'interrupted').

    ``on_death(name, exit_status)`` is called for the first child that exits, before this
    returns (and so before the caller stops the others).
    """
    try:
        while True:
            dead = group.first_dead()
            if dead is not None:
                code = int(dead.returncode if dead.returncode is not None else -1)
                if on_death is not None:
                    on_death(dead.name, code)
                return f"node {dead.name} exited with status {code}"
            time.sleep(poll_s)
    except KeyboardInterrupt:
        return "interrupted"


def stop_graph(group: ProcessGroup, nodes: bool = True) -> dict[str, int]:
    """Stop and reap ``group`` even if a first Ctrl-C lands in the middle (later ones are
    ignored: :func:`~nbvs_ros.procs.interrupt_on_termination`); the exit status of each.

    ``nodes``: the children are nodes, which write their threads' stacks on
    :data:`~nbvs_ros.procs.DUMP_STACKS_SIGNAL`: one that does not stop is asked for them
    before it is killed (a hang then shows where it hung in the node's log)."""
    dump = DUMP_STACKS_SIGNAL if nodes else None
    try:
        return group.stop(dump_signal=dump)
    except KeyboardInterrupt:  # the first Ctrl-C came during the stop: finish it
        return group.stop(dump_signal=dump)
