"""The daq stage's z axis, without ROS or hardware: no z_channel = no z axis (one line), the
AO volts V = z / gain and their range, and the software-timed ramp's steps."""

from __future__ import annotations

import pytest

from nbvs_ros.backends.hardware.stage import (
    MANUAL_NO_Z,
    NO_Z_AXIS,
    DaqStageConfig,
    StageError,
    z_steps,
    z_volts,
)


def test_a_daq_stage_without_z_channel_has_no_z_axis() -> None:
    with pytest.raises(StageError) as info:
        z_volts(DaqStageConfig(), 1e-6)
    assert str(info.value) == NO_Z_AXIS
    assert "z_channel" in NO_Z_AXIS and "z_gain_m_per_v" in NO_Z_AXIS
    assert "\n" not in NO_Z_AXIS and "\n" not in MANUAL_NO_Z


def test_z_volts_and_ao_range() -> None:
    cfg = DaqStageConfig(z_channel="ao2", z_gain_m_per_V=10e-6)
    assert z_volts(cfg, 25e-6) == pytest.approx(2.5)
    assert cfg.z_physical_channel == "Dev1/ao2"
    with pytest.raises(StageError, match=r"needs 11 V on Dev1/ao2, outside its AO range"):
        z_volts(cfg, 110e-6)


def test_z_ramp_steps_cover_the_move_at_the_speed() -> None:
    steps = z_steps(0.0, 10e-6, 20e-6, 0.02)  # 0.5 s at 20 ms a step: 25 steps of 0.4 um
    assert len(steps) == 25
    assert steps[0] == pytest.approx(0.4e-6) and steps[-1] == 10e-6
    assert z_steps(5e-6, 5e-6, 1e-6, 0.02) == [5e-6]
