"""Tests of :mod:`nbvs_ros.report`.

``example_session()`` is a cached 1 s simulated session (about 3 s to make once per test run);
tests must not mutate it (use ``dataclasses.replace`` for variants).
"""

from __future__ import annotations

from functools import lru_cache

from nbvs_ros.session_data import SessionData


@lru_cache(maxsize=1)
def example_session() -> SessionData:
    from nbvs_ros.core.control.measurement import simulate_measurement
    from nbvs_ros.core.control.trajectory import band_limited_white_noise
    from nbvs_ros.session_data import from_simulated

    m = simulate_measurement(trajectory=band_limited_white_noise(duration_s=1.0))
    return from_simulated(m, session_id="test-1s")
