"""``--rig`` of ``nbvs launch`` / ``nbvs demo``: combinations that cannot work are refused
with one line and exit status 2 before anything starts (the command in this process,
``cli.main``); the overrides of an NI-DAQmx rig."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from nbvs_ros.commands import rigs
from tests.helpers.session_fixtures import run_cli_capsys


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
def test_launch_refuses_bad_rig_flags(
    tmp_path: Path, monkeypatch, capsys, argv: list[str], names: str
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    code, out, err = run_cli_capsys(argv, capsys)
    assert code == 2, out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and names in lines[0], err
    assert "Traceback" not in err and "nbvs launch: domain" not in out


def test_demo_refuses_a_rig_it_does_not_know(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    code, _out, err = run_cli_capsys(["demo", "--rig", "nidaqmx"], capsys)  # `launch`'s rig
    assert code == 2 and "invalid choice: 'nidaqmx'" in err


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
