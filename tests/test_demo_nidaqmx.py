"""``nbvs demo --rig nidaqmx-sim``: the whole session through the real nidaqmx library over
gRPC against a private ``nbvs sim-daq``; it recovers Table II like the sim path, the JSON and
the bag say which rig recorded it, and nothing is left running afterwards.  The demo runs in
this process (``cli.main``); its children carry ``NBVS_TEST_TAG`` in their environment."""

from __future__ import annotations

import json
import time
import uuid
from pathlib import Path

import pytest

from tests.helpers.procscan import processes_with_env
from tests.helpers.session_fixtures import run_cli

pytestmark = [pytest.mark.late_lane, pytest.mark.ros, pytest.mark.slow]

#: Table II of the paper (the simulated sample: config/sim_plant.yaml, core.model.rig), 1/Pa and s.
J0 = 9.11e-6
J = (-2.37e-6, -1.51e-6, -1.53e-6, -2.08e-6)
TAU = (5.08e-5, 4.65e-4, 2.9e-3, 2.53e-2)
#: The moduli of that series: E(0) = 1 / J(0) = 1 / (J0 + sum J_i), E(inf) = 1 / J0.
E_INSTANT_PA = 1.0 / (J0 + sum(J))
E_RELAXED_PA = 1.0 / J0
#: nbvs sim-daq's default board latency (AO -> AI), samples.
SIM_DAQ_LATENCY = 3


def _tagged(tag: str) -> list[str]:
    """Live processes whose environment carries ``NBVS_TEST_TAG=<tag>`` (the demo's tree)."""
    return [f"{pid}: {cmd[:120]}" for pid, cmd in processes_with_env("NBVS_TEST_TAG", tag).items()]


def _bag_rig_info(bag: Path) -> list[dict]:
    """/nbvs/rig/info messages of the bag, read with rosbags (not the project's reader)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/nbvs/rig/info"]
        return [
            json.loads(reader.deserialize(raw, c.msgtype).data)
            for c, _t, raw in reader.messages(connections=conns)
        ]


def test_demo_through_nidaqmx_and_sim_daq_recovers_table_ii(tmp_path: Path) -> None:
    tag = uuid.uuid4().hex
    t0 = time.monotonic()
    out = run_cli(
        ["demo", "--rig", "nidaqmx-sim", "--json", "s.json", "--no-report"],
        tmp_path,
        env={"NBVS_TEST_TAG": tag},
    )
    wall = time.monotonic() - t0
    assert out.code == 0, out.output()
    assert "sim-daq listening on 127.0.0.1:" in out.out
    result = out.json("s.json")

    # Table II within 3 % per parameter, the moduli within 0.5 %, like the sim path.
    fit = result["prony"]
    errors = {"J0": fit["J0"] / J0 - 1}
    for i, (j, tau) in enumerate(zip(J, TAU, strict=True), 1):
        errors[f"J{i}"] = fit["J"][i - 1] / j - 1
        errors[f"tau{i}"] = fit["tau"][i - 1] / tau - 1
    e_instant = result["instantaneous_modulus_Pa"] / E_INSTANT_PA - 1
    e_relaxed = result["relaxed_modulus_Pa"] / E_RELAXED_PA - 1
    print(
        f"nidaqmx-sim demo in {wall:.1f} s: "
        + ", ".join(f"{k} {100 * v:+.3f} %" for k, v in errors.items())
        + f"; E(0) {100 * e_instant:+.3f} %, E(inf) {100 * e_relaxed:+.3f} %"
    )
    assert all(abs(v) <= 0.03 for v in errors.values()), errors
    assert abs(e_instant) <= 0.005 and abs(e_relaxed) <= 0.005, (e_instant, e_relaxed)

    # The rig that ran: the JSON and the bag say the same.
    rig = result["rig"]
    assert rig["backend"] == "nidaqmx"
    assert rig["transport"] == "grpc"
    assert rig["nidaqmx_version"] == "1.7.0"
    assert (rig["device"], rig["ao_channel"], rig["ai_channel"]) == ("Dev1", "Dev1/ao0", "Dev1/ai0")
    assert rig["latency_samples"] == SIM_DAQ_LATENCY
    recorded = _bag_rig_info(Path(result["bag"]))
    assert recorded, "the bag has no /nbvs/rig/info"
    assert all(r == rig for r in recorded), (recorded, rig)
    # The stage was driven through the board (ao1), soft at x = 0 and hard at 5 mm (core.model.rig).
    assert result["stage"]["soft"]["x_m"] == 0.0 and result["stage"]["hard"]["x_m"] == 0.005

    # Nothing of the demo (graph nodes, the sim-daq server) is left running.
    deadline = time.monotonic() + 10.0
    while _tagged(tag) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _tagged(tag), _tagged(tag)
