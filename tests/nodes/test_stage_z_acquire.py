"""Stage z and /nbvs/rig/acquire over DDS: a z move is latched with point.z and moves
sim_plant's surface (free before the tip's gap is closed, in contact after), acquire
refusals, the white-noise density and the free lever's thermal variance against the closed
forms, move refusals, and the withdrawal of z when the stage node is SIGINTed."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from rclpy.node import Node

from nbvs_ros.launch import default_config_dir, node_argv, write_overrides
from tests.helpers.services import call_answered

pytestmark = [pytest.mark.late_lane, pytest.mark.ros]

KB = 1.380649e-23  # J/K
GAP = 1e-6  # the tip starts 1 um above the surface (surface_position_m)
K_T, C_T, NOISE = 0.08, 70e-9, 0.5e-3  # N/m, m/V, V rms at the plant's 50 kHz
PLANT = {
    "surface_position_m": GAP,
    "spring_constant_n_per_m": K_T,
    "sensitivity_m_per_v": C_T,
    "noise_v_rms": NOISE,
    "hard_reference_x_m": 2.5e-3,
}


def _wait(fut, timeout: float = 60.0):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    assert done.wait(timeout), "no answer"
    return fut.result()


def _until(pred, timeout: float = 30.0, poll: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(poll)
    return pred()


def _start(processes, tmp_path, plant: dict | None = PLANT, *stage: str):
    if plant is not None:
        files = write_overrides({"sim_plant": plant}, tmp_path)
        processes.start(
            "sim_plant", node_argv("sim_plant", default_config_dir(), files["sim_plant"])
        )
    argv = node_argv("xy_stage", default_config_dir())
    for p in ("settle_s:=0.0", *stage):
        argv += ["-p", p]
    return processes.start("xy_stage", argv)


class Probe:
    def __init__(self, ros_context, executor) -> None:
        from nbvs_msgs.srv import AcquireSignal, MoveStage, SelectSurface

        from nbvs_ros.graph import Topics

        self.node = Node("z_probe", context=ros_context)
        executor.add_node(self.node)
        self.move_cli = self.node.create_client(MoveStage, Topics.STAGE_MOVE)
        self.select_cli = self.node.create_client(SelectSurface, Topics.SELECT_SURFACE)
        self.acq_cli = self.node.create_client(AcquireSignal, Topics.RIG_ACQUIRE)
        self.types = (AcquireSignal, MoveStage, SelectSurface)

    def select(self, surface: str):
        assert self.select_cli.wait_for_service(timeout_sec=60.0)
        return _wait(self.select_cli.call_async(self.types[2].Request(surface=surface)))

    def move(self, axes="z", z=0.0, speed=1e-3, x=0.0, y=0.0):
        assert self.move_cli.wait_for_service(timeout_sec=60.0)
        req = self.types[1].Request(axes=axes, x_m=x, y_m=y, z_m=z, max_speed_m_per_s=speed)
        return _wait(self.move_cli.call_async(req))

    def acquire(self, rate: float, n: int, run_id: str = "acq"):
        # a read, safe to repeat: a fresh client's first answer can be lost (services.py)
        req = self.types[0].Request(run_id=run_id, sample_rate_hz=rate, n_samples=n)
        return call_answered(self.acq_cli, req, "acquire", attempts=3, timeout_s=20.0)


def _position(node):
    from geometry_msgs.msg import PointStamped

    from nbvs_ros.graph import LATCHED_QOS, Topics

    got: list = []
    node.create_subscription(PointStamped, Topics.STAGE_POSITION, got.append, LATCHED_QOS.profile())
    return lambda: got[-1] if got else None


def test_z_move_is_latched_and_moves_the_simulated_surface(
    ros_context, executor, processes, tmp_path
) -> None:
    _start(processes, tmp_path, {**PLANT, "noise_v_rms": 0.0, "temperature_k": 1e-3})
    probe = Probe(ros_context, executor)
    assert probe.select("hard").success
    free = probe.acquire(50e3, 1000, "free")
    assert free.success and not free.in_contact, free.message
    assert free.record.signal == "photodiode" and free.record.unit == "V"
    assert free.record.record_length == 1000 and free.record.last
    assert free.record.run_id == "free" and free.record.surface == "hard"

    resp = probe.move("z", 0.9e-6)  # still 100 nm short of the surface
    assert resp.success and resp.z_m == pytest.approx(0.9e-6), resp.message
    assert not probe.acquire(50e3, 1000).in_contact
    resp = probe.move("z", GAP + 30e-9)  # 30 nm past first contact on the rigid reference
    assert resp.success, resp.message
    latest = _position(probe.node)
    pos = _until(latest)
    assert pos is not None and pos.point.z == pytest.approx(GAP + 30e-9)
    assert pos.header.frame_id == "hard" and pos.point.x == 5e-3
    touch = probe.acquire(50e3, 1000, "touch")
    assert touch.success and touch.in_contact, touch.message
    # rigid reference, 0 V: the lever deflects by the whole 30 nm, read as d / C_t from the
    # first sample on (the acquire lets the strictly proper plant catch up with the move)
    v = np.frombuffer(touch.record.data)
    assert v[0] == pytest.approx(30e-9 / C_T, rel=1e-3)
    assert np.mean(v) == pytest.approx(30e-9 / C_T, rel=1e-6)
    assert probe.select("soft").success  # a lateral move keeps z
    pos = _until(lambda: (p := latest()) is not None and p.header.frame_id == "soft" and p)
    assert pos and pos.point.z == pytest.approx(GAP + 30e-9)


def test_acquire_noise_density_and_free_thermal_variance(
    ros_context, executor, processes, tmp_path
) -> None:
    # no thermal motion first (T ~ 0): the white noise alone, rms scaling with sqrt(rate)
    _start(processes, tmp_path, {**PLANT, "temperature_k": 1e-3})
    probe = Probe(ros_context, executor)
    assert probe.select("soft").success
    for rate in (50e3, 500e3):
        r = probe.acquire(rate, 100_000)
        assert r.success, r.message
        v = np.frombuffer(r.record.data)
        assert np.std(v) == pytest.approx(NOISE * math.sqrt(rate / 50e3), rel=0.02)
    a, b = (np.frombuffer(probe.acquire(50e3, 1000).record.data) for _ in range(2))
    assert not np.array_equal(a, b)  # fresh noise every call


def test_free_lever_thermal_variance(ros_context, executor, processes, tmp_path) -> None:
    _start(processes, tmp_path)
    probe = Probe(ros_context, executor)
    assert probe.select("soft").success
    rate, n = 100e3, 200_000  # 2 s: 1.5 kHz line width, ~2 % standard error of the variance
    r = probe.acquire(rate, n, "thermal")
    assert r.success and not r.in_contact, r.message
    v = np.frombuffer(r.record.data)
    thermal = 0.971 * KB * 298.15 / K_T / (1.09 * C_T) ** 2
    white = NOISE**2 * rate / 50e3
    assert np.var(v) == pytest.approx(thermal + white, rel=0.1)
    assert thermal > 5 * white  # the lever's motion dominates


@pytest.mark.parametrize(
    ("rate", "n", "expect"),
    [
        (0.0, 10, "sample_rate_hz = 0 Hz is outside (0, 2e+06]"),
        (3e6, 10, "sample_rate_hz = 3e+06 Hz is outside"),
        (math.nan, 10, "sample_rate_hz = nan Hz"),
        (50e3, 0, "n_samples = 0 is outside [1, 2000000]"),
        (50e3, 3_000_000, "n_samples = 3000000 is outside"),
        (1.0, 100_000, "more than max_acquire_samples"),
    ],
)
def test_acquire_refusals(rate, n, expect, ros_context, executor, processes, tmp_path) -> None:
    files = write_overrides({"sim_plant": PLANT}, tmp_path)
    processes.start("sim_plant", node_argv("sim_plant", default_config_dir(), files["sim_plant"]))
    probe = Probe(ros_context, executor)
    r = probe.acquire(rate, n)
    assert not r.success and expect in r.message, r.message
    assert "\n" not in r.message
    assert processes.first_dead() is None


def test_move_refusals(ros_context, executor, processes, tmp_path) -> None:
    # 10 s: the first select waits for sim_plant to follow (within move_timeout_s), which
    # once took over 2 s on a loaded machine; the 50 s move below still exceeds it
    _start(processes, tmp_path, PLANT, "move_timeout_s:=10.0")
    probe = Probe(ros_context, executor)
    r = probe.move("z", 1e-6)
    assert not r.success and "not known yet" in r.message, r.message
    assert probe.select("soft").success
    cases = [
        (dict(axes="up"), "unknown axes 'up'"),
        (dict(z=200e-6), "z_m = 0.0002 m is outside the z travel [-0.0001, 0.0001] m"),
        (dict(z=math.inf), "z_m = inf is not finite"),
        (dict(speed=0.0), "max_speed_m_per_s = 0.0 must be finite and > 0"),
        (dict(speed=math.nan), "max_speed_m_per_s = nan"),
        (dict(axes="xy", x=math.nan), "x_m = nan is not finite"),
        (dict(z=50e-6, speed=1e-6), "takes 50 s, more than move_timeout_s = 10 s"),
    ]
    for kw, expect in cases:
        r = probe.move(**kw)
        assert not r.success and expect in r.message, (kw, r.message)
        assert r.z_m == 0.0 and r.x_m == 0.0
    # capped by the stage's max_speed_m_per_s (20 um/s): 20 um asked at 1 m/s takes >= 1 s
    t0 = time.monotonic()
    r = probe.move("z", 20e-6, speed=1.0)
    assert r.success and time.monotonic() - t0 >= 1.0, r.message
    assert processes.first_dead() is None


def test_stage_withdraws_z_when_interrupted(ros_context, executor, processes, tmp_path) -> None:
    stage = _start(processes, tmp_path, PLANT, "park_z_m:=-5e-6")
    probe = Probe(ros_context, executor)
    assert probe.select("soft").success
    assert probe.move("z", 2e-6).success
    latest = _position(probe.node)
    assert _until(lambda: (p := latest()) and p.point.z == pytest.approx(2e-6))
    os.kill(stage.popen.pid, signal.SIGINT)
    stage.popen.wait(timeout=30)
    assert stage.popen.returncode == 0
    log = "\n".join(stage.lines)
    assert "withdrawn: z from 2e-06 to -5e-06 m" in log, log[-1500:]
    assert _until(lambda: latest().point.z == pytest.approx(-5e-6), 10.0)
