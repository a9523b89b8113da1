"""compliance_estimator (built in the test's process): a request that overtakes its runs'
first blocks waits for them (bounded) instead of failing with "never received"; an unknown id
still fails."""

from __future__ import annotations

import time

import numpy as np
import pytest

from nbvs_ros.waiting import wait_future, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FS = 50_000.0
BLOCK = 10_000


def _publish_run(pub, run_id: str, signal: str, unit: str, x: np.ndarray) -> None:
    from nbvs_ros.msgconv import make_block

    n_blocks = -(-x.size // BLOCK)
    for k in range(n_blocks):
        pub.publish(
            make_block(
                run_id,
                signal,
                unit,
                x[k * BLOCK : (k + 1) * BLOCK],
                first_sample_index=k * BLOCK,
                sample_rate_hz=FS,
                block_index=k,
                last=k == n_blocks - 1,
                record_start_index=0,
                record_length=x.size,
            )
        )


def test_estimate_waits_for_a_run_not_yet_seen(inproc):
    from nbvs_msgs.msg import SignalBlock
    from nbvs_msgs.srv import EstimateCompliance

    from nbvs_ros.core.model.rig import Calibration
    from nbvs_ros.graph import BLOCK_QOS, Topics
    from tests.core.test_compliance import make_record

    inproc.start("compliance_estimator")
    node = inproc.client
    pub_force = node.create_publisher(SignalBlock, Topics.FORCE, BLOCK_QOS.profile())
    pub_defl = node.create_publisher(SignalBlock, Topics.DEFLECTION, BLOCK_QOS.profile())
    srv = node.create_client(EstimateCompliance, Topics.ESTIMATE)
    wait_until(srv.service_is_ready, 60.0, "estimator service")
    wait_until(
        lambda: pub_force.get_subscription_count() and pub_defl.get_subscription_count(),
        30.0,
        "estimator subscriptions",
    )

    p, h = make_record(duration_s=2.0, seed=3)
    k = Calibration().spring_constant_N_per_m
    d_soft = p / k
    d_hard = d_soft + h

    def unknown_id() -> None:
        req = EstimateCompliance.Request(
            session_id="s", soft_run_id="nope-soft", hard_run_id="nope-hard", order=2
        )
        t0 = time.monotonic()
        resp = wait_future(srv.call_async(req), 60.0, "estimate (unknown id)")
        assert not resp.success and "was never received on /nbvs/force" in resp.message
        assert 8.0 < time.monotonic() - t0 < 30.0  # waited its bounded 10 s, then said so

    # The request goes first; the runs' blocks follow 2 s later.
    req = EstimateCompliance.Request(
        session_id="s", soft_run_id="s-late-soft", hard_run_id="s-late-hard", order=2
    )
    fut = srv.call_async(req)
    time.sleep(2.0)
    assert not fut.done(), f"answered before the runs existed: {fut.result().message}"
    _publish_run(pub_force, "s-late-soft", "force", "N", p)
    _publish_run(pub_defl, "s-late-soft", "deflection", "m", d_soft)
    _publish_run(pub_defl, "s-late-hard", "deflection", "m", d_hard)
    resp = wait_future(fut, 60.0, "estimate")
    assert resp.success, resp.message + "\n" + inproc.log("compliance_estimator")[-2000:]
    unknown_id()
