"""Hostile requests to the real nodes over DDS: refused with a message, the node keeps serving.

A request that used to kill its node (and with it, through the launcher, the whole graph) must
come back as ``success = false`` with one line naming the problem, and the node must answer the
next request.  The nodes are built in the test's process (``inproc``): a callback that raises
ends their spin as it would end their process, and ``check_alive`` says so.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.fault]


def answer(client, request, timeout_s: float = 60.0, graph=None):
    """The response of one call, or a failed assertion naming the service (or a dead node)."""
    assert client.wait_for_service(timeout_sec=60.0), f"{client.srv_name} never appeared"
    done = threading.Event()
    fut = client.call_async(request)
    fut.add_done_callback(lambda _f: done.set())
    for _ in range(int(timeout_s / 0.2)):
        if done.wait(0.2):
            return fut.result()
        if graph is not None:
            graph.check_alive()  # NodeDied: a callback raised answering the request
    pytest.fail(f"{client.srv_name}: no answer within {timeout_s:g} s")


def assert_alive(graph, name: str) -> None:
    assert name in graph.nodes
    graph.check_alive()


def test_huge_trajectory_is_refused_and_the_server_keeps_serving(inproc):
    from nbvs_msgs.srv import GenerateTrajectory, GetTrajectory

    from nbvs_ros.graph import Topics

    inproc.start("trajectory_server")
    node = inproc.client
    gen = node.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)
    get = node.create_client(GetTrajectory, Topics.GET_TRAJECTORY)

    huge = GenerateTrajectory.Request()
    huge.spec.duration_s = 1e6  # 5e10 samples at 50 kHz: 373 GiB of float64
    resp = answer(gen, huge, graph=inproc)
    assert not resp.success
    assert "max_samples" in resp.message and "duration_s" in resp.message, resp.message
    assert "\n" not in resp.message
    assert len(resp.trajectory.samples) == 0
    assert_alive(inproc, "trajectory_server")

    ok = GenerateTrajectory.Request()
    ok.spec.duration_s = 0.1
    resp = answer(gen, ok)
    assert resp.success, resp.message
    # 0.1 s at the default 50 kHz: 5000 samples, an independent count
    assert len(resp.trajectory.samples) == 5000
    got = answer(get, GetTrajectory.Request(waveform_id=resp.trajectory.waveform_id))
    assert got.success and len(got.trajectory.samples) == 5000
    assert_alive(inproc, "trajectory_server")


def test_stored_trajectories_are_bounded_by_bytes(inproc):
    from nbvs_msgs.srv import GenerateTrajectory, GetTrajectory

    from nbvs_ros.graph import Topics

    # 1 MiB of samples kept: 0.5 s at 50 kHz is 25 000 samples = 200 kB, so 5 fit, not 6
    inproc.start("trajectory_server", overrides={"trajectory_server": {"max_stored_bytes": 2**20}})
    node = inproc.client
    gen = node.create_client(GenerateTrajectory, Topics.GENERATE_TRAJECTORY)
    get = node.create_client(GetTrajectory, Topics.GET_TRAJECTORY)
    ids = []
    for seed in range(8):
        req = GenerateTrajectory.Request()
        req.spec.duration_s, req.spec.seed = 0.5, seed
        resp = answer(gen, req)
        assert resp.success, resp.message
        ids.append(resp.trajectory.waveform_id)
    kept = [i for i in ids if answer(get, GetTrajectory.Request(waveform_id=i)).success]
    assert kept == ids[-5:], kept  # floor(2**20 / 200_000) = 5 newest


def _publish_run(pub_force, pub_defl, run_id: str, surface: str, rng) -> None:
    from nbvs_ros.msgconv import make_block

    n, fs = 4096, 50e3
    # a pressed tip: 3 nN preload with 0.5 nN noise; deflection 10 nm with 1 nm noise
    for pub, signal, unit, mean, rms in (
        (pub_force, "force", "N", 3e-9, 0.5e-9),
        (pub_defl, "deflection", "m", 10e-9, 1e-9),
    ):
        data = mean + rms * rng.standard_normal(n)
        pub.publish(
            make_block(
                run_id,
                signal,
                unit,
                data,
                first_sample_index=0,
                sample_rate_hz=fs,
                block_index=0,
                last=True,
                record_length=n,
                surface=surface,
            )
        )


def test_same_soft_and_hard_run_is_refused_and_the_estimator_keeps_serving(inproc):
    from nbvs_msgs.msg import SignalBlock
    from nbvs_msgs.srv import EstimateCompliance

    from nbvs_ros.graph import BLOCK_QOS, Topics

    inproc.start("compliance_estimator")
    node = inproc.client
    pub_force = node.create_publisher(SignalBlock, Topics.FORCE, BLOCK_QOS.profile())
    pub_defl = node.create_publisher(SignalBlock, Topics.DEFLECTION, BLOCK_QOS.profile())
    est = node.create_client(EstimateCompliance, Topics.ESTIMATE)
    assert est.wait_for_service(timeout_sec=60.0)
    _publish_run(pub_force, pub_defl, "hostile-soft", "soft", np.random.default_rng(1))

    # The same-run refusal comes before any run is looked up (no wait for the record): it
    # does not depend on the published run having arrived yet.
    same = EstimateCompliance.Request(
        session_id="hostile", soft_run_id="hostile-soft", hard_run_id="hostile-soft"
    )
    resp = answer(est, same, graph=inproc)
    assert not resp.success
    assert "same run" in resp.message and "hostile-soft" in resp.message, resp.message
    assert_alive(inproc, "compliance_estimator")

    nxt = answer(est, EstimateCompliance.Request(soft_run_id="hostile-soft", hard_run_id="x1"))
    assert not nxt.success and "'x1'" in nxt.message and "never received" in nxt.message
    assert_alive(inproc, "compliance_estimator")


@pytest.mark.parametrize(
    "field, value",
    [("soft_run_id", "../../etc/passwd"), ("hard_run_id", "/tmp/x"), ("session_id", "a b")],
)
def test_unsafe_ids_in_an_estimate_request_are_refused(inproc, field, value):
    from nbvs_msgs.srv import EstimateCompliance

    from nbvs_ros.graph import Topics

    inproc.start("compliance_estimator")
    node = inproc.client
    est = node.create_client(EstimateCompliance, Topics.ESTIMATE)
    req = EstimateCompliance.Request(soft_run_id="s1", hard_run_id="h1")
    setattr(req, field, value)
    resp = answer(est, req)
    assert not resp.success
    assert field in resp.message and repr(value) in resp.message, resp.message
    assert_alive(inproc, "compliance_estimator")
