"""``--rig`` of ``nbvs launch`` / ``nbvs demo``: combinations that cannot work are refused
with one line and exit status 2 before anything starts; the overrides of an NI-DAQmx rig."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nbvs_ros.commands import rigs

REPO = Path(__file__).resolve().parents[2]


def _nbvs(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("ROS_DOMAIN_ID", None)
    return subprocess.run(
        [sys.executable, "-m", "nbvs_ros.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["launch", "--grpc-address", "127.0.0.1:1"], "--rig nidaqmx"),
        (["launch", "--rig", "sim", "--grpc-address", "127.0.0.1:1"], "--rig nidaqmx"),
        (["launch", "--sim", "--rig", "nidaqmx"], "--sim"),
        (["launch", "--rig", "nidaqmx", "--grpc-address", "localhost"], "host:port"),
        (["launch", "--rig", "nidaqmx", "--rig-file", "x.yaml"], "--rig-file"),
    ],
)
def test_launch_refuses_bad_rig_flags(tmp_path: Path, argv: list[str], names: str) -> None:
    out = _nbvs(*argv, cwd=tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and names in lines[0], out.stderr
    assert "Traceback" not in out.stderr and "nbvs launch: domain" not in out.stdout


def test_demo_refuses_a_rig_it_does_not_know(tmp_path: Path) -> None:
    out = _nbvs("demo", "--rig", "nidaqmx", cwd=tmp_path)  # a real rig is `launch`'s
    assert out.returncode == 2 and "invalid choice: 'nidaqmx'" in out.stderr


def _args(**kw) -> argparse.Namespace:
    base = {"rig": None, "sim": False, "grpc_address": None, "rig_file": None}
    return argparse.Namespace(**{**base, **kw})


def test_sim_is_the_alias_of_rig_sim() -> None:
    assert rigs.launch_rig(_args(sim=True)) == "sim"
    assert rigs.launch_rig(_args(sim=True, rig="sim")) == "sim"
    assert rigs.launch_rig(_args()) is None
    assert rigs.launch_rig(_args(rig="nidaqmx", grpc_address="10.0.0.2:31763")) == "nidaqmx"


def test_daq_overrides_set_both_nodes_and_replace_the_sim_stage() -> None:
    both = {"daq_rig": {"grpc_address": "h:1"}, "xy_stage": {"grpc_address": "h:1"}}
    assert rigs.daq_overrides("h:1", "manual") == both
    # the simulated stage moves onto the DAQ with its z axis on the sim-daq's ao2
    assert rigs.daq_overrides(None, "sim") == {
        "xy_stage": {"backend": "daq", "z_channel": "Dev1/ao2"}
    }
    assert rigs.daq_overrides(None, "daq") == {}
    # the demo's sample rate goes to the node that clocks the board; the plant's parameters
    # (a rig file's) stay with the simulated board
    moved = rigs.for_rig_nodes(
        {"sim_plant": {"sample_rate_hz": 40e3, "noise_v_rms": 1e-3}, "z_piezo_driver": {"a": 1}},
        "nidaqmx-sim",
    )
    assert moved == {"z_piezo_driver": {"a": 1}, "daq_rig": {"sample_rate_hz": 40e3}}
