"""Which rig a launched graph drives: ``--rig`` of ``nbvs launch`` and ``nbvs demo``.

* ``sim``: the simulated plant (sim_plant) and the sim stage (xy_stage backend ``sim``).
* ``nidaqmx`` (launch): a real rig through NI-DAQmx: daq_rig in sim_plant's place and
  xy_stage with a DAQ-driven (or manual) stage; ``--grpc-address`` sets both nodes'
  ``grpc_address`` (the NI gRPC Device Server), else the local NI-DAQmx driver.
* ``nidaqmx-sim`` (demo): the same nodes against ``nbvs sim-daq``, a simulated NI-DAQmx board
  the demo starts privately (its own process group, stopped on every exit path): the whole
  session runs through the real nidaqmx library over gRPC, the code a real rig runs.

Also the rig's parameter overrides: ``--rig-file`` (:func:`load_rig`), merged with a
command's own (:func:`merge`, the one merge; :func:`graph_overrides` for ``start_graph``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..procs import ProcessGroup

if TYPE_CHECKING:
    from ..io.rig_file import RigDescription

LAUNCH_RIGS = ("sim", "nidaqmx")
DEMO_RIGS = ("sim", "nidaqmx-sim")
#: The rig side of the graph on an NI-DAQmx rig (real or simulated).
DAQ_RIG_NODES = ("daq_rig", "xy_stage")
#: The stage z input of the simulated board (``nbvs sim-daq``: ao2, 10 um/V): where a stage
#: that the params files leave to the simulation (backend ``sim``) is wired on the DAQ.
SIM_DAQ_Z_CHANNEL = "Dev1/ao2"
#: How long the demo waits for ``nbvs sim-daq`` to print its port (s): it compiles (or loads
#: from cache) the plant kernel first.
SIM_DAQ_START_S = 60.0
SIM_DAQ_READY = "sim-daq: listening on 127.0.0.1:"
#: The demo's sim-daq: wall time an emptied AO buffer may wait for its next block (s).
SIM_DAQ_STALL_S = 5.0


def launch_rig(args: argparse.Namespace) -> str | None:
    """The rig ``nbvs launch`` starts (``--sim`` = ``--rig sim``), or None (the graph only).

    ValueError (one line) for flags that do not go together; checked before anything starts.
    """
    rig = args.rig
    if args.sim:
        if rig not in (None, "sim"):
            raise ValueError(f"--sim is --rig sim; it contradicts --rig {rig} (drop one)")
        rig = "sim"
    if args.grpc_address is not None and rig != "nidaqmx":
        raise ValueError(
            "--grpc-address is the NI gRPC Device Server of an NI-DAQmx rig; add --rig nidaqmx "
            "(or drop --grpc-address)"
        )
    if args.grpc_address is not None:
        check_grpc_address(args.grpc_address)
    if getattr(args, "rig_file", None) is not None and rig != "sim":
        raise ValueError("--rig-file describes the simulated rig; add --sim (or drop --rig-file)")
    return rig


def check_grpc_address(addr: str) -> None:
    """ValueError unless ``addr`` is ``host:port`` (port 1..65535)."""
    host, sep, port = addr.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(
            f"--grpc-address {addr!r} is not host:port (e.g. 127.0.0.1:31763, the NI gRPC "
            "Device Server's address)"
        )


def daq_overrides(grpc_address: str | None, stage_backend: str) -> dict[str, dict]:
    """Parameter overrides of the NI-DAQmx rig nodes.

    ``grpc_address`` (None = keep the params files') goes to daq_rig and xy_stage; the stage
    backend ``sim`` (it moves sim_plant, which does not run here) becomes ``daq``, with the
    z axis on ``SIM_DAQ_Z_CHANNEL`` (the sim-daq's wiring; a params file that already says
    ``daq`` or ``manual`` keeps its own channels).
    """
    out: dict[str, dict] = {"daq_rig": {}, "xy_stage": {}}
    if grpc_address is not None:
        out["daq_rig"]["grpc_address"] = grpc_address
        out["xy_stage"]["grpc_address"] = grpc_address
    if stage_backend == "sim":
        out["xy_stage"]["backend"] = "daq"
        out["xy_stage"]["z_channel"] = SIM_DAQ_Z_CHANNEL
    return {node: values for node, values in out.items() if values}


def config_stage_backend(config_dir: Path) -> str:
    """The ``backend`` of ``<config_dir>/xy_stage.yaml`` ('' if unreadable: the node says)."""
    try:
        doc = yaml.safe_load((config_dir / "xy_stage.yaml").read_text(encoding="utf-8")) or {}
        return str(doc["xy_stage"]["ros__parameters"].get("backend", "sim"))
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return ""


def merge(*sources: dict[str, dict]) -> dict[str, dict]:
    """``{node: {param: value}}`` merged in order (later sources win per parameter).

    The one merge of parameter overrides (rig file, flags, a command's own settings).
    """
    merged: dict[str, dict] = {}
    for source in sources:
        for node, values in source.items():
            merged.setdefault(node, {}).update(values)
    return merged


def load_rig(rig_file: Path | None) -> RigDescription | None:
    """The loaded ``--rig-file`` description, or None; RigFileError (a ValueError) if bad."""
    if rig_file is None:
        return None
    # Lazy: the rig file's plant check loads numba, which `nbvs --help` must not pay for.
    from ..io.rig_file import load_rig_file

    return load_rig_file(rig_file)


def graph_overrides(
    rig: RigDescription | None, flags: dict[str, dict], overrides_dir: Path | None
) -> dict[str, Any]:
    """``start_graph`` keywords: the rig description's parameters, then ``flags``' (e.g.
    the trajectory flags' ``sample_rate_hz``), which win for the same parameter; none of
    either: no keywords.  ``overrides_dir``: where the override params files are written."""
    merged = merge(rig.overrides if rig is not None else {}, flags or {})
    if not merged:
        return {}
    return {"overrides": merged, "overrides_dir": overrides_dir}


def for_rig_nodes(overrides: dict[str, dict], rig: str) -> dict[str, dict]:
    """The demo's overrides moved to the nodes of ``rig``: on an NI-DAQmx rig the sample
    rate goes to daq_rig instead of sim_plant, and the plant's parameters (a rig file's) are
    dropped (``nbvs sim-daq --rig-file`` simulates that plant)."""
    if rig == "sim":
        return overrides
    out = {node: dict(values) for node, values in overrides.items() if node != "sim_plant"}
    rate = overrides.get("sim_plant", {}).get("sample_rate_hz")
    if rate is not None:
        out.setdefault("daq_rig", {})["sample_rate_hz"] = rate
    return out


def sim_daq_argv(rig_file: Path | None) -> list[str]:
    """``nbvs sim-daq`` of this interpreter and source tree on a free port.

    ``--reset-on-start``: the simulated plant re-approaches (state at rest) at every AO
    generation, as sim_plant does at every run.  Without it the board's plant is frozen
    between generations and keeps the piezo hysteresis state and the sample's creep history
    of the run before (daq_rig's latency probe included): every MIIC iteration would start
    from another state than the sim path's, and the hard reference run from the soft run's.

    ``--stall-underflow-s``: not ``--realtime``, the board runs at the client's pace, and an
    AO buffer left empty for ``SIM_DAQ_STALL_S`` of wall time stands in for the underflow.
    The 1 s default underflowed demo runs on a loaded machine (two cores, other graphs
    running: a block came > 1 s late mid-run); the demo tests the chain, not the machine's
    scheduling, so the limit is above daq_rig's watchdog_s (3 s), which names a stopped
    driver first.  Honest underflows are the fault tests' (``--realtime``, ``--fault``).
    """
    argv = [
        *(sys.executable, "-m", "nbvs_ros.cli", "sim-daq", "--port", "0", "--reset-on-start"),
        *("--stall-underflow-s", f"{SIM_DAQ_STALL_S:g}"),
    ]
    if rig_file is not None:
        argv += ["--rig-file", str(rig_file)]
    return argv


def start_sim_daq(
    rig_file: Path | None, sink=None, timeout_s: float = SIM_DAQ_START_S
) -> tuple[ProcessGroup, str]:
    """Start ``nbvs sim-daq`` in a group of its own; (the group, its ``127.0.0.1:PORT``).

    The caller stops the group on every exit path.  RuntimeError (one line) when the server
    exits or prints no port within ``timeout_s``; the group is stopped then.
    """
    group = ProcessGroup(sink=sink)
    try:
        child = group.start("sim-daq", sim_daq_argv(rig_file))
        deadline = time.monotonic() + timeout_s
        while True:
            for line in list(child.lines):
                if line.startswith(SIM_DAQ_READY):
                    port = line[len(SIM_DAQ_READY) :].strip()
                    if port.isdigit():
                        return group, f"127.0.0.1:{port}"
            if child.returncode is not None:
                time.sleep(0.1)  # the pump may still hold its last words
                tail = "; ".join(child.lines[-3:]) or "no output"
                raise RuntimeError(
                    f"nbvs sim-daq exited (status {child.returncode}) before listening: {tail}"
                )
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"nbvs sim-daq printed no '{SIM_DAQ_READY}<port>' line within "
                    f"{timeout_s:g} s; run `nbvs sim-daq --port 0` by hand to see why"
                )
            time.sleep(0.05)
    except BaseException:
        group.stop(grace_s=2.0)
        raise
