"""Done-when of issue 12: ``nbvs demo`` runs the trajectory it is given, records it (session
JSON and bag) and still recovers the simulated sample.

Truths: the flags themselves (the record's mean / rms / length / band, computed from the
bag's samples) and sim_plant's Prony series in config/sim_plant.yaml.

The demo runs in this process (``cli.main``); the refused ``nbvs measure`` ran on the shared
launched graph (tests/helpers/session_fixtures.py ``miscal_launch``, 50 kHz like the paper's).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from nbvs_ros.bag.reader import BagReader
from nbvs_ros.launch import default_config_dir
from tests.commands.cli_procs import session_events
from tests.helpers.session_fixtures import run_cli

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FLAGS = ["--preload", "5e-9", "--rms", "8e-10", "--duration", "4", "--cutoff", "3000"]
WANT = {
    "kind": "white_noise",
    "rms_N": 8e-10,
    "preload_N": 5e-9,
    "duration_s": 4.0,
    "cutoff_Hz": 3000.0,
    "sample_rate_Hz": 50000.0,
    "f_min_Hz": None,
    "seed": 0,
}
#: Per Prony parameter, relative (the issue's acceptance figure).
TOLERANCE = 0.03


def test_demo_runs_records_and_recovers_with_the_chosen_trajectory(tmp_path):
    out = run_cli(["demo", *FLAGS, "--json", "s.json", "--no-report"], tmp_path)
    assert out.code == 0, out.output()
    result = out.json("s.json")
    traj = result["trajectory"]
    assert {k: traj[k] for k in WANT} == WANT, traj
    assert traj["id"].startswith("traj-") and traj["n_samples"] == 200_000  # 4 s x 50 kHz

    # the bag: the latched trajectory, its samples and the end event's summary
    bag = result["bag"]
    msgs = [m for _t, _ns, m in BagReader(bag).deserialized("/nbvs/trajectory")]
    assert len(msgs) == 1 and msgs[0].waveform_id == traj["id"]
    x = np.asarray(msgs[0].samples)
    assert x.size == 200_000 and msgs[0].sample_rate_hz == 50000.0
    assert x.mean() == pytest.approx(5e-9, rel=1e-9) and x.std() == pytest.approx(8e-10, rel=1e-9)
    spec = np.abs(np.fft.rfft(x - x.mean()))
    f = np.fft.rfftfreq(x.size, 1 / 50000.0)
    assert spec[f > 3000.0].max() < 1e-9 * spec.max() and spec[(f > 0) & (f <= 3000)].min() > 0
    params = json.loads(msgs[0].parameters_json)
    assert (params["rms_N"], params["preload_N"], params["cutoff_Hz"]) == (8e-10, 5e-9, 3000.0)
    events = session_events(bag)
    assert events[0]["options"]["trajectory_request"]["cutoff_Hz"] == 3000.0
    assert events[-1]["summary"]["trajectory"] == traj
    # the estimator fitted the excited band only (override recorded next to the log)
    assert "cutoff_hz: 3000.0" in next(tmp_path.glob("*-params/compliance*")).read_text()

    # the simulated sample is recovered within 3 % per Prony parameter
    truth = yaml.safe_load((default_config_dir() / "sim_plant.yaml").read_text())
    truth = truth["sim_plant"]["ros__parameters"]
    p = result["prony"]
    assert result["order"] == len(truth["prony_tau_s"])
    pairs = [("J0", p["J0"], truth["prony_j0_per_pa"])]
    for key, true in (("J", truth["prony_j_per_pa"]), ("tau", truth["prony_tau_s"])):
        pairs += [
            (f"{key}{i + 1}", a, b) for i, (a, b) in enumerate(zip(p[key], true, strict=True))
        ]
    errors = {name: abs(a / b - 1) for name, a, b in pairs}
    print("relative Prony errors (%):", {k: round(100 * v, 3) for k, v in errors.items()})
    assert max(errors.values()) < TOLERANCE, errors


def test_measure_refuses_another_sample_rate_than_the_running_rigs(miscal_launch):
    """``nbvs measure --sample-rate 100000 --cutoff 4500 --no-record`` on a graph at 50 kHz."""
    out = miscal_launch["refused"]
    assert out.code == 2, out.output()
    lines = [ln for ln in out.err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, out.err
    assert "--sample-rate 100000 Hz" in lines[0] and "z_piezo_driver's 50000 Hz" in lines[0]
    assert "learning" not in out.out and "iteration 1" not in out.out
    assert json.loads((miscal_launch["work"] / "m.json").read_text())["ok"] is False
