"""Prony-series helpers: the delta-method standard error of the creep compliance."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from nbvs_ros.core.identification.analysis import AnalysisResult
from nbvs_ros.core.model.prony import creep_band, creep_compliance


@lru_cache(maxsize=1)
def _analysis() -> AnalysisResult:
    """Analysis of the 1 s simulated session that tests/report uses (seed 0, deterministic)."""
    from nbvs_ros.core.control.measurement import simulate_measurement
    from nbvs_ros.core.control.trajectory import band_limited_white_noise

    m = simulate_measurement(trajectory=band_limited_white_noise(duration_s=1.0))
    assert isinstance(m.analysis, AnalysisResult)
    return m.analysis


def test_creep_band_matches_finite_differences() -> None:
    a = _analysis()
    ser, cov = a.joint_fit.series, a.joint_fit.covariance
    t = np.array([1e-5, 1e-3, 1e-1])
    sd = creep_band(ser, cov, t)
    assert sd is not None and np.all(sd > 0)
    # gradient check of J(t) against the analytic one used in creep_band
    n = ser.order
    p0 = np.r_[ser.J0_per_Pa, ser.J_per_Pa, ser.tau_s]

    def J(p: np.ndarray) -> np.ndarray:
        return creep_compliance(t, p[0], p[1 : n + 1], p[n + 1 :])

    g = np.empty((t.size, p0.size))
    for k in range(p0.size):
        h = 1e-6 * abs(p0[k])
        dp = np.zeros_like(p0)
        dp[k] = h
        g[:, k] = (J(p0 + dp) - J(p0 - dp)) / (2 * h)
    sd_fd = np.sqrt(np.einsum("ij,jk,ik->i", g, cov, g))
    np.testing.assert_allclose(sd, sd_fd, rtol=1e-4)
    assert creep_band(ser, None, t) is None
