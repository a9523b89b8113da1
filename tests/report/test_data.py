"""Session-level report numbers: the z-axis response of the simulated session."""

from __future__ import annotations

import pytest

from nbvs_ros.report.data import session_frequency_response

from . import example_session


def test_session_frequency_response_bandwidth() -> None:
    fr = session_frequency_response(example_session())
    # simulated rig: 10 nm/V, first -3 dB crossing 1.27 kHz (the dip only just reaches -3 dB,
    # so estimation noise moves the crossing by a few %)
    assert fr.dc_gain == pytest.approx(10e-9, rel=0.05)
    assert fr.bandwidth_Hz is not None and 1.1e3 < fr.bandwidth_Hz < 1.35e3
