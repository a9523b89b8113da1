"""trajectory_server (built in the test's process) and its request defaults over DDS: a 0 /
'' TrajectorySpec field takes the server's parameter, a set field wins, and the reply states
the resolved settings.

The truths are independent of the generator: the record's mean is the preload, its standard
deviation the rms, its length duration x rate, and its rfft is zero above the cutoff.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.nodes.test_hostile_requests import answer

pytestmark = [pytest.mark.ros]

#: The server's defaults in this test (none of them the paper's).
SERVER = {
    "kind": "multisine",
    "rms_n": 2e-10,
    "preload_n": 1.5e-9,
    "duration_s": 0.4,
    "cutoff_hz": 2000.0,
    "sample_rate_hz": 20000.0,
    "f_min_hz": 100.0,
}


def _check_record(wf, rms_N: float, preload_N: float, n: int, rate: float, cutoff: float):
    x = np.frombuffer(wf.samples) if not isinstance(wf.samples, np.ndarray) else wf.samples
    assert x.size == n
    assert wf.sample_rate_hz == rate and wf.cutoff_hz == cutoff
    assert x.mean() == pytest.approx(preload_N, rel=1e-9)
    assert x.std() == pytest.approx(rms_N, rel=1e-9)
    spec = np.abs(np.fft.rfft(x - x.mean()))
    f = np.arange(spec.size) * rate / n
    assert spec[f > cutoff * (1 + 1e-9)].max() < 1e-9 * spec.max()
    return x, spec, f


def test_server_parameters_are_the_defaults_and_request_fields_win(inproc):
    from nbvs_msgs.srv import GenerateTrajectory

    from nbvs_ros.graph import Topics
    from nbvs_ros.msgconv import trajectory_record, trajectory_spec

    inproc.start("trajectory_server", overrides={"trajectory_server": SERVER})
    node = inproc.client
    gen = node.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)

    # 1. everything unset: the server's parameters
    resp = answer(gen, GenerateTrajectory.Request(spec=trajectory_spec()), graph=inproc)
    assert resp.success, resp.message
    x, spec, f = _check_record(resp.trajectory, 2e-10, 1.5e-9, 8000, 20000.0, 2000.0)
    assert resp.trajectory.kind == "multisine"
    assert spec[(f > 0) & (f < 100.0 - 1e-9)].max() < 1e-9 * spec.max()  # f_min 100 Hz
    for text in (
        "multisine",
        "rms 2e-10 N",
        "preload 1.5e-09 N",
        "duration 0.4 s",
        "cutoff 2000 Hz",
        "sample rate 20000 Hz",
        "f_min 100 Hz",
        "8000 samples",
    ):
        assert text in resp.message, resp.message
    rec = trajectory_record(resp.trajectory)
    assert rec["f_min_Hz"] == 100.0 and rec["duration_s"] == 0.4 and rec["seed"] is None

    # 2. some fields set: they win, the others stay the server's
    req = GenerateTrajectory.Request(
        spec=trajectory_spec(kind="white_noise", rms_N=1e-10, cutoff_Hz=1000.0, seed=7)
    )
    resp = answer(gen, req, graph=inproc)
    assert resp.success, resp.message
    _check_record(resp.trajectory, 1e-10, 1.5e-9, 8000, 20000.0, 1000.0)
    params = json.loads(resp.trajectory.parameters_json)
    assert params["seed"] == 7 and resp.trajectory.kind == "white_noise"
    assert "seed 7" in resp.message and "cutoff 1000 Hz" in resp.message

    # 3. the merged settings break a rule: refused with one line naming it
    bad = GenerateTrajectory.Request(spec=trajectory_spec(rms_N=1e-9))  # 1.5 nN < 5 x 1 nN
    resp = answer(gen, bad, graph=inproc)
    assert not resp.success and "preload_N" in resp.message and "\n" not in resp.message
    bad = GenerateTrajectory.Request(spec=trajectory_spec(kind="white_noise", f_min_Hz=50.0))
    resp = answer(gen, bad, graph=inproc)
    assert not resp.success and "white noise" in resp.message, resp.message
    bad = GenerateTrajectory.Request(spec=trajectory_spec(cutoff_Hz=12000.0))  # Nyquist 10 kHz
    resp = answer(gen, bad, graph=inproc)
    assert not resp.success and "Nyquist" in resp.message, resp.message


def test_allow_low_preload_parameter(inproc):
    from nbvs_msgs.srv import GenerateTrajectory

    from nbvs_ros.graph import Topics
    from nbvs_ros.msgconv import trajectory_spec

    inproc.start("trajectory_server", overrides={"trajectory_server": {"allow_low_preload": True}})
    node = inproc.client
    gen = node.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)
    # preload 4 x rms: below the 5 x rule, still > 0 for this flat-spectrum record
    req = GenerateTrajectory.Request(
        spec=trajectory_spec(rms_N=5e-10, preload_N=2e-9, duration_s=0.2)
    )
    resp = answer(gen, req, graph=inproc)
    assert resp.success, resp.message
    assert "low preload allowed" in resp.message
    x = np.asarray(resp.trajectory.samples)
    assert x.min() > 0 and x.mean() == pytest.approx(2e-9, rel=1e-9)
